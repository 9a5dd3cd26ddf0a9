"""Automatic segmentation of a hand demonstration into reach / manipulation segments / withdraw
(thesis Sec. 2.3.3: Eqs. 2.6-2.10 and Algorithm 1).

Pipeline: motion reference trajectories s(t) of the palm per Cartesian dimension (Eq. 2.6) and
s_gap(t) of the finger gap (Eq. 2.7); GRASP / RELEASE candidates from their extrema (Eq. 2.8); for every
candidate pair the reach and withdraw phases are fitted by one DMP each and the manipulation phase is
segmented by Algorithm 1 (Eq. 2.9); the pair minimising J_whole = J_reach + J_mani + J_withdraw wins
(Eq. 2.10).

Readings chosen where the thesis leaves room (each one needed for the method to work on the data):

* Derivatives are taken per sample (finite differences in units per frame, the tracker runs at a fixed
  30 fps), then smoothed by a centred moving average.  In SI units the acceleration term of Eq. 2.6
  dominates s(t) for strokes of a few Hz (|a|/|v| = omega > 1 s^-1), so the minima of s(t) would sit in
  the middle of each stroke; per frame |a|/|v| = omega * dt < 1 and the minima of s(t) are the stroke
  turning points, as the thesis' key points ("hand movements may change at the local minima of the
  velocity and acceleration").  It also gives the lambda dependence of Table 2.1 (lambda = 0 is
  different, lambda >= 0.2 nearly constant).
* Local extrema are those of scipy.signal.find_peaks with a prominence of at least `prominence` times
  the largest value of the signal family (all palm dimensions together for s(t); s_gap for itself).  The
  raw definition returns every noise wiggle of a resting hand or of a dimension that hardly moves; those
  wiggles would become spurious key points and GRASP candidates.  The palm's extrema also need a relative
  depth (palm_extrema, depth = 0.6): a minimum of s^i counts when its prominence is at least 0.6 of the
  lower of its two bounding peaks (the motion really slows down between two movements), a maximum when its
  prominence is at least 0.6 of its height.  Noise splits the top of a speed bell into two bumps with a
  shallow dip between them; such dips passed the absolute prominence and Algorithm 1 kept them (the
  fitting error of a noisy phase is mostly noise, and two DMPs fit more of it than one).  Both depths are
  scale-free, so on a slow movement (a lift and put back at 0.1 m/s) the noise's own bumps and dips pass
  them too: an extremum also needs a prominence in sqrt(s^i) (~ sqrt(lam) |v^i|) of at least
  noise_prominence = 4 x sqrt(lam) x the velocity noise the data has (motion_noise: the spread of the
  smoothed velocity about its 1 s moving average; noise_level's second differences do not see noise the
  tracker's smoothing has correlated).  Measured on the grasp-surface tuning four (8 trials, clean 2
  manipulation segments each) with 3 / 5 mm added noise, 5 seeds: the same structure in >= 4 of 5 seeds
  for 4 / 0 trials without it, 5 / 7 with it (6 seed sets: 2-4 / 0 -> 5-8 / 6-8); vMCI subject1-2 15 / 15
  of 15 either way (6 seed sets, both levels: 163 -> 172 of 180); factors 3 and 5 and a 17-frame window
  were scanned too.  A 1 s window counts part of a fast periodic motion as noise: one generated
  Chop of 66 loses half its strokes (6 -> 3); the 17-frame window keeps it but held 7 fewer vMCI runs
  (165 of 180).
* s_gap (Eq. 2.7, lambda_gap = 0.5 whatever the palm's lambda): its events are the closing and opening
  episodes of the finger gap (gap_episodes: the gap moves in one direction faster than 0.1 of its own
  95th-percentile speed and changes by at least gap_prominence = 0.15 of the demonstration's own range,
  5th-95th percentile), one s_gap maximum each; a pause in one direction no longer than the smoothing
  width (the noise's correlation time) does not split an episode: with 5 mm of added noise a small grasp
  closing (~17 mm of an 80 mm range) broke into pieces below the amplitude and the hold was lost.  An
  absolute threshold, or a fraction of the largest s_gap
  of the run, misses the small closing of a hand whose relaxing after the release is four times larger.
  The derivatives are moving-averaged over at least gap_smoothing = 3 frames, widened with the noise
  level estimated from the demonstration itself (noise_width: 35 x noise / the gap's own speed scale;
  7-11 frames on the Kinect-like synthetic sets, 3 on marker data, 9 / 13 with 3 / 5 mm added noise).
  A hand pre-shapes (opens) during the reach and relaxes during the withdraw, so "the first / last
  maximum of s_gap" of the literal text is the pre-shaping / relaxing, not the grasp / release.
  Following the text ("the GRASP point occurs after the human closes the hand", "the RELEASE point
  happens before the human opens the hand") the events are split by the sign of the gap velocity, and an
  event counts only together with the palm (find_holds; tested at the instant it takes effect, gap_instant:
  a closing when completed, an opening at its onset): a grasp is a closing near a palm dwell after a
  reach, the hold ends at the next closing or pre-shaping opening after the palm travelled (carried /
  manipulated object), or at an opening in the same dwell (one dwell: squeeze, press, pick and put back).
  Where no hold exists the anchors are the literal first closing and last opening maxima.
* GRASP / RELEASE instants of a hold (issue 17), by the kind of hold.  Eq. 2.8 puts the key point at the
  palm dwell (a minimum of the palm motion); what execution needs is the gripper's close / open instant, the
  moment the object starts to follow the hand and the moment it is let go.  ONE-DWELL holds (squeeze,
  press, pick and put back: grasp and release share the dwell, the palm does not move): the finger-gap
  events, gap_instant: the closing has slowed to event_fraction = 0.5 of its peak gap speed (the hand has
  closed), the opening of the release reaches it (the hand starts opening).  CARRIED objects (grasp and
  release dwell distinct: Place, Chop, Saw): the object starts moving when the closed hand leaves the grasp
  dwell and comes to rest when the hand arrives at the release dwell, so the grasp is the palm's departure
  from the grasp dwell and the release its arrival at the release dwell (dwell_departure): the first sample
  after the dwell's speed minimum, and after the closing's s_gap maximum, from which the palm speed
  stays above the level for min_segment_time (a noise bump in the dwell is shorter than a movement); the
  arrival symmetric, the last such sample before the release dwell's minimum and the release opening (so
  never after that minimum: a hand that sets the object down and leaves at once has its release at the
  bottom of the speed dip).  The speed is the magnitude of the moving-averaged velocity VECTOR
  (velocity_speed), in which the tracker noise cancels; the average of the speed magnitudes keeps the
  noise's bias (about 1.1 x noise / dt on a resting hand), which on noisier recordings pushed the level up
  and the release early.  Levels (carried_speed): departure_fraction 0.02 (grasp) / arrival_fraction 0.01
  (release) of the demonstration's 95th-percentile speed + rest_factor 8 x the speed's noise (velocity_noise:
  the noise_level seen through the smoothing), and at least rest_speed = 15 mm/s each: on a low-noise
  tracker (VICON) a slow mover's fractions are 2-7 mm/s, below the drift of a hand that adjusts its grip on
  the object still on its support, and timed that drift (grasps up to 1.1 s early, releases up to 1 s late; the 4
  tuning people of the grasp-surface recordings); the vMCI box carriers' levels are above 15 mm/s anyway.
  The object starts moving once the hand has clearly left
  (lifted off its support) and comes to rest as the hand comes nearly to rest, hence the lower arrival
  level.  Measured with the box time known (subject1-2 of the vMCI recordings, 30 cycles): the gap's
  closing end is within 3 frames of the box starting to move in at most 60 % for any threshold; for the
  release, the palm's speed minimum is within 3 frames in 44 % (subject1, whose dwells are long and flat:
  median 4 frames late) and 75 % (subject2), the palm's vertical velocity reaching zero in 17 % / 50 %,
  the deceleration peak in none, the opening onset of the fingers in 11 % / 33 % (most of these releases
  have no finger opening near the set-down), so the arrival it is.  Without a release opening inside the
  hold, the release is the arrival before each palm-motion minimum before the hold's end, chosen by
  Eq. 2.10; when none of these lies after the grasp (a noise "opening" during the transport posed as the
  letting go), the arrival before each of the first palm-motion minima after the grasp.
* Back-to-back repetitions (split_repetitions): one repetition per hold, split at the palm-motion minimum
  in the middle half between a hold's end and the next grasp (where the withdraw turns into the reach).
* The thresholds (dwell_speed 0.15, event_window 0.6 s, gap_prominence 0.15, gap_smoothing 3,
  event_fraction 0.5, noise width 35, departure_fraction 0.02, arrival_fraction 0.01, rest_factor 8, depth
  0.6, min_extent 0.2; noise_prominence 4 also on the grasp-surface tuning four) were chosen on the
  shipped synthetic sets plus the generated failure cases (one-dwell,
  back-to-back, finger dropouts) and on two of the three people of the real vMCI recordings
  (scripts/evidence_ch2.py, real_data.md); the third person was held out (it has been looked at eleven times
  since, see the README).  rest_speed 15 mm/s was chosen on those plus four of the seven people of the
  grasp-surface recordings (129F, 995W, AJZ8, F413, by name order); HKRD, T895, A5C6B22C1EE8D are held out.
* Eq. 2.8 candidates come from the motion of the palm as a whole, sum_i s^i(t), moving-averaged over the
  dwell time scale (dwell_window = 17 frames, ~0.55 s): C_grasp = the first up to three of its local minima
  after the grasp anchor, C_release = the last up to three before the release anchor; pairs need
  t_grasp < t_release.  Per-dimension minima (the literal reading) fail: a single coordinate has zero
  velocity wherever it reverses (the arc of a reach, every stroke), and while the hand rests on the
  object the minimum of an unsmoothed s(t) is wherever the tracker noise is lowest, anywhere in the dwell.
  These candidates now serve a demonstration without a hold and a hold without a release opening; the
  grasp / release of a hold are its gap events (one dwell) or the palm's departure / arrival (carried).
  Measured on 66 synthetic Place / Chop / Saw demonstrations (the shipped six plus 60 other seeds, truth =
  the generator's object-motion start / stop): grasp and release within 3 frames in 64 (the misses: a Place of
  the slower test demonstrator, release 4 frames early; a Saw, release 4 frames late), stroke count right in
  65 (one Chop 3 of 6, see noise_prominence).
* Algorithm 1 is implemented as written (per dimension the smallest local minimum of s^i after the
  first local maximum of s^i inside (t_start, t_end); a split is kept when it lowers the error), but
  memoised: SEGMENT(t_start, t_end) and FITDMP(t_start, t_end) are each computed once.  Extrema are those
  of the whole-trajectory s(t) that fall inside the segment.  Every segment lasts at least
  min_segment_time = 0.2 s (7 samples at 30 fps, a short human sub-movement), so a candidate closer than
  that to a segment end is skipped.  Without it, the noise minimum inside the release dwell splits off a
  3-4 sample "segment" of resting hand, which always lowers the error a little (measured: 28 of 44
  synthetic chop / saw label sequences alternate correctly with 3 samples, 40 of 44 with 0.2 s).  Likewise
  each part spans at least min_extent = 0.2 of the spatial extent of the segment it splits (bounding-box
  diagonal, ManipulationSegmenter.extent): the slow set-down at the end of a transport, or the lift-off at
  its start, moves the palm a few cm of a 1 m transport and is no sub-movement; which of them got a key
  point depended on the noise.  Measured on subject1-2 of the vMCI recordings with 3 / 5 mm added noise
  (5 seeds): the full structure was the same in >= 4 of 5 seeds for 5 / 2 of 15 runs, 7 / 5 with the
  depth alone, 9 / 3 with the extent alone, 15 / 12 with both (12 = the runs whose number of repetitions
  is stable at 5 mm); the strokes of all 65 generated Place / Chop / Saw demonstrations that segment are
  kept up to depth 0.7 and min_extent 0.4 (depth 0.8 loses one, min_extent 0.5 two).  A cost per key
  point instead (16 x 3 n_basis x the noise variance) removed the synthetic strokes.
* FITDMP is dmp.segment_fit_error: one DMP fitted to samples t_start..t_end (inclusive) and rolled out
  with the segment's own start, goal and duration.  Consecutive segments share their boundary sample,
  whose error is zero (a rollout starts exactly at y0), so no sample is counted twice in J_whole.
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from manip_learning_ros.demonstration.dmp import DEFAULT_N_BASIS, DMP, segment_fit_error

DEFAULT_SMOOTHING = 5
DEFAULT_PROMINENCE = 0.02
DEFAULT_DEPTH = 0.6
DEFAULT_MIN_EXTENT = 0.2
DEFAULT_MIN_SEGMENT = 3
DEFAULT_MIN_SEGMENT_TIME = 0.2
DEFAULT_GAP_SMOOTHING = 3
DEFAULT_GAP_PROMINENCE = 0.15
DEFAULT_DWELL_WINDOW = 17
DEFAULT_DWELL_SPEED = 0.15
DEFAULT_EVENT_WINDOW = 0.6
DEFAULT_LAM_GAP = 0.5
DEFAULT_EVENT_FRACTION = 0.5
NOISE_WIDTH = 35.0
MAX_WIDTH = 31
DEFAULT_GAP_STILL = 0.1
DEFAULT_DEPARTURE_FRACTION = 0.02
DEFAULT_ARRIVAL_FRACTION = 0.01
DEFAULT_REST_FACTOR = 8.0
DEFAULT_REST_SPEED = 0.015
DEFAULT_NOISE_PROMINENCE = 4.0


def moving_average(y, window):
    """Centred moving average along axis 0 (edges use the available samples only)."""
    y = np.asarray(y, dtype=float)
    window = int(window)
    if window < 1:
        raise ValueError(f'moving average window must be >= 1, got {window}')
    if window == 1:
        return y.copy()
    kernel = np.ones(window)
    flat = y.reshape(y.shape[0], -1)
    num = np.stack([np.convolve(flat[:, j], kernel, mode='same') for j in range(flat.shape[1])], 1)
    den = np.convolve(np.ones(y.shape[0]), kernel, mode='same')
    return (num / den[:, None]).reshape(y.shape)


def motion_reference(y, lam=0.5, smoothing=DEFAULT_SMOOTHING):
    """s(t) = lam v(t)^2 + (1 - lam) a(t)^2 per dimension (Eqs. 2.6, 2.7), derivatives per sample.

    y: (n,) or (n, D).  Returns s with the shape of y.
    """
    y = np.asarray(y, dtype=float)
    if not 0.0 <= lam <= 1.0:
        raise ValueError(f'lambda must be in [0, 1], got {lam}')
    if y.shape[0] < 3:
        raise ValueError('motion reference needs at least 3 samples')
    if not np.all(np.isfinite(y)):
        raise ValueError('trajectory contains NaN or inf')
    v = moving_average(np.gradient(y, axis=0), smoothing)
    a = moving_average(np.gradient(v, axis=0), smoothing)
    return lam * v ** 2 + (1.0 - lam) * a ** 2


def local_minima(s, min_prominence=0.0, depth=0.0, root_prominence=0.0):
    """Indices of the local minima of the 1-D signal s (>= 0) with at least this prominence, whose prominence
    is at least `depth` times the lower of the two peaks that bound it (the valley goes that part of the
    way down), and whose prominence in sqrt(s) is at least root_prominence."""
    s = np.asarray(s, dtype=float)
    idx, props = scipy.signal.find_peaks(-s, prominence=max(min_prominence, 0.0))
    keep = props['prominences'] >= depth * (props['prominences'] + s[idx])
    if root_prominence > 0.0 and idx.size:
        keep &= scipy.signal.peak_prominences(-np.sqrt(np.maximum(s, 0.0)), idx)[0] >= root_prominence
    return idx[keep]


def local_maxima(s, min_prominence=0.0, depth=0.0, root_prominence=0.0):
    """Indices of the local maxima of the 1-D signal s (>= 0) with at least this prominence, whose prominence
    is at least `depth` times their height, and whose prominence in sqrt(s) is at least root_prominence."""
    s = np.asarray(s, dtype=float)
    idx, props = scipy.signal.find_peaks(s, prominence=max(min_prominence, 0.0))
    keep = props['prominences'] >= depth * s[idx]
    if root_prominence > 0.0 and idx.size:
        keep &= scipy.signal.peak_prominences(np.sqrt(np.maximum(s, 0.0)), idx)[0] >= root_prominence
    return idx[keep]


def palm_extrema(s, prominence=DEFAULT_PROMINENCE, depth=DEFAULT_DEPTH, root_prominence=0.0):
    """Per-dimension (minima, maxima) of s (n, D), prominence relative to the largest s of all dims, relative
    depth `depth`, prominence in sqrt(s) root_prominence (local_minima, local_maxima)."""
    scale = float(np.max(s)) if s.size else 0.0
    p = prominence * scale
    return ([local_minima(s[:, i], p, depth, root_prominence) for i in range(s.shape[1])],
            [local_maxima(s[:, i], p, depth, root_prominence) for i in range(s.shape[1])])


def motion_noise(y, smoothing=DEFAULT_SMOOTHING, window=MAX_WIDTH):
    """Noise of the per-frame velocity of y (n, D) as s(t) sees it (moving-averaged over `smoothing`): its
    spread about its own moving average over `window` frames (~1 s at 30 fps), the lower quartile of the
    absolute deviation / 0.3186 (the quartile of |N(0, 1)|), the median over the dimensions. noise_level
    (second differences) misses noise that the tracker's smoothing has made correlated over a few frames:
    3 mm of white noise added to the grasp-surface recordings reads 0.5 mm there, while it moves the palm's
    smoothed velocity by about as much as a slow lift's."""
    v = moving_average(np.gradient(np.asarray(y, dtype=float), axis=0), smoothing)
    v = v.reshape(v.shape[0], -1)
    deviation = v - moving_average(v, window)
    spread = np.percentile(np.abs(deviation - np.median(deviation, axis=0)), 25.0, axis=0) / 0.3186
    return float(np.median(spread))


def noise_level(y):
    """Robust white-noise standard deviation of a sampled signal (n,) or (n, D), from its second differences
    (whose std is sqrt(6) sigma for white noise): the lower quartile of their absolute deviation, / 0.3186
    (the quartile of |N(0, 1)|), the median over the dimensions. A hand's motion is smooth at the frame
    scale and it rests or moves slowly much of the time, so the lower quartile sees the noise even when the
    hand moves fast in up to three quarters of the samples."""
    d2 = np.diff(np.asarray(y, dtype=float), 2, axis=0)
    d2 = d2.reshape(d2.shape[0], -1)
    spread = np.percentile(np.abs(d2 - np.median(d2, axis=0)), 25.0, axis=0) / 0.3186
    return float(np.median(spread)) / np.sqrt(6.0)


def noise_width(y, minimum, per_noise=NOISE_WIDTH):
    """Moving-average width (odd, frames) for the derivatives of y: at least `minimum`, widened with the
    noise level estimated from y itself (noise_level) relative to the signal's own speed scale (95th
    percentile of its per-frame speed): width = per_noise * noise / scale."""
    y = np.asarray(y, dtype=float)
    v = np.gradient(y, axis=0).reshape(y.shape[0], -1)
    scale = float(np.percentile(np.linalg.norm(moving_average(v, DEFAULT_SMOOTHING), axis=1), 95))
    wanted = per_noise * noise_level(y) / scale if scale > 0 else 0.0
    width = max(int(minimum), int(np.ceil(wanted)))
    return min(width + 1 - width % 2, MAX_WIDTH)


def gap_range(finger_gap):
    """The demonstration's own open / closed finger-gap range: 95th minus 5th percentile (m)."""
    return float(np.diff(np.percentile(np.asarray(finger_gap, dtype=float), [5.0, 95.0]))[0])


def gap_episodes(gap, v_gap, amplitude, still, bridge=0):
    """Closing / opening episodes [(a, b)] of the finger gap: maximal runs of samples whose gap velocity
    v_gap has one sign and a magnitude of at least `still` (per frame), that change the (smoothed) gap by
    at least `amplitude`. A hold between two movements of the same sign splits them; a pause of at most
    `bridge` samples (noise within one movement) does not."""
    gap, v_gap = np.asarray(gap, dtype=float), np.asarray(v_gap, dtype=float)
    label = np.where(np.abs(v_gap) >= still, np.sign(v_gap), 0.0)
    edges = np.flatnonzero(np.diff(label)) + 1
    for a, b in zip(np.r_[0, edges], np.r_[edges, label.size]):
        if label[a] == 0 and 0 < a and b < label.size and b - a <= bridge and label[a - 1] == label[b]:
            label[a:b] = label[b]
    edges = np.flatnonzero(np.diff(label)) + 1
    out = []
    for a, b in zip(np.r_[0, edges], np.r_[edges, label.size] - 1):
        if label[a] != 0 and abs(gap[b] - gap[a]) >= amplitude:
            out.append((int(a), int(b)))
    return out


def gap_events(finger_gap, lam=0.5, smoothing=DEFAULT_GAP_SMOOTHING, prominence=DEFAULT_GAP_PROMINENCE,
               still=DEFAULT_GAP_STILL):
    """(closing, opening): the maxima of s_gap (Eq. 2.7), one per closing / opening episode of the finger gap
    (gap_episodes: the gap moves faster than `still` of its own 95th-percentile speed and changes by at
    least `prominence` of the demonstration's own range, gap_range). `smoothing` is the smallest moving
    average; it widens with the noise (noise_width)."""
    gap = np.asarray(finger_gap, dtype=float)
    width = noise_width(gap, smoothing)
    s_gap = motion_reference(gap, lam, width)
    smooth, v_gap = moving_average(gap, width), gap_velocity(gap, smoothing)
    closing, opening = [], []
    for a, b in gap_episodes(smooth, v_gap, prominence * gap_range(smooth),
                             still * float(np.percentile(np.abs(v_gap), 95)), bridge=width):
        (closing if v_gap[a] < 0 else opening).append(a + int(np.argmax(s_gap[a:b + 1])))
    return np.array(closing, dtype=int), np.array(opening, dtype=int)


def gap_velocity(finger_gap, smoothing=DEFAULT_GAP_SMOOTHING):
    """Finger-gap velocity (m per frame), centred moving average over at least `smoothing` samples, widened
    with the noise (noise_width)."""
    gap = np.asarray(finger_gap, dtype=float)
    return moving_average(np.gradient(gap), noise_width(gap, smoothing))


def gap_instant(v_gap, event, fraction=DEFAULT_EVENT_FRACTION, closing=True):
    """The grasp / release instant of one finger-gap event (an s_gap maximum, gap_events): for a closing,
    the first sample after it where the closing speed has fallen below `fraction` of its peak (the hand has
    finished closing, the object starts to follow); for an opening, the first sample of its run above
    `fraction` of its peak (the hand starts opening). The peak is the largest speed of the same sign
    within the event's run of one-signed velocity."""
    v = -np.asarray(v_gap, dtype=float) if closing else np.asarray(v_gap, dtype=float)
    n, i = len(v), int(event)
    lo, hi = i, i
    while lo > 0 and v[lo - 1] > 0:
        lo -= 1
    while hi < n - 1 and v[hi + 1] > 0:
        hi += 1
    level = fraction * float(np.max(v[lo:hi + 1])) if v[i] > 0 else 0.0
    j = i
    if closing:
        while j < n - 1 and v[j] > level:
            j += 1
    else:
        while j > 0 and v[j - 1] > level:
            j -= 1
    return j


def palm_motion(s_palm, window=DEFAULT_DWELL_WINDOW):
    """Motion of the palm as a whole: sum of s^i over the Cartesian dimensions, moving-averaged over the
    dwell time scale (window frames), whose minima are the GRASP / RELEASE candidates."""
    return moving_average(np.sum(s_palm, axis=1), window)


def grasp_release_candidates(motion_minima, closing, opening, count=3):
    """C_grasp, C_release of Eq. 2.8 (sorted).

    C_grasp: the first `count` local minima of the palm motion after the first closing maximum of s_gap;
    C_release: the last `count` local minima before the last opening maximum of s_gap.
    """
    mins, closing, opening = np.asarray(motion_minima), np.asarray(closing), np.asarray(opening)
    grasp = mins[mins > closing[0]][:count] if closing.size else mins[:0]
    release = mins[mins < opening[-1]][-count:] if opening.size else mins[:0]
    return grasp.astype(int), release.astype(int)


def palm_speed(palm, dt, smoothing=DEFAULT_SMOOTHING):
    """Palm speed (m/s), per-sample finite differences, centred moving average over `smoothing` samples."""
    return moving_average(np.linalg.norm(np.gradient(np.asarray(palm, dtype=float), axis=0), axis=1) / dt,
                          smoothing)


def dwell_mask(palm, dt, smoothing=DEFAULT_SMOOTHING, dwell_speed=DEFAULT_DWELL_SPEED):
    """(N,) True where the palm dwells: speed below dwell_speed times its 95th-percentile speed."""
    speed = palm_speed(palm, dt, smoothing)
    return speed < dwell_speed * np.percentile(speed, 95)


def dwell_departure(speed, event, window, level, persist, arrival=False, after=0):
    """Carried object: the instant the palm leaves the grasp dwell (arrival=False) or arrives at the release
    dwell (arrival=True). speed: smoothed palm speed; event: the hold's closing / release opening (an s_gap
    maximum, gap_events); the dwell's minimum is the slowest sample, on the speed moving-averaged over
    `persist` samples (a dwell is slow for a while; the velocity of a stroke passes through zero at its
    turning point only for an instant), within `window` samples of the closing, or within 2 window samples
    before the opening but not before `after` (arrival: the grasp's departure + persist; the object cannot
    come to rest before it was lifted, and those persist samples move by the departure's definition; an
    opening before that bound is searched after: the 2 window samples from the bound). Departure: from
    max(minimum, event) on (the gap is closing), the first sample from which the speed stays above `level`
    for `persist` samples (a noise bump inside the dwell is shorter than a movement); arrival, symmetric:
    walking back from the minimum, the last such sample. Without one within 2 window samples, the start."""
    speed = np.asarray(speed, dtype=float)
    n, event = len(speed), int(event)
    if arrival:
        lo = min(max(event - 2 * window, int(after), 0), n - 1)
        hi = event if event >= lo else min(lo + 2 * window, n - 1)
    else:
        lo, hi = max(event - window, 0), min(event + window, n - 1)
    minimum = lo + int(np.argmin(moving_average(speed, persist)[lo:hi + 1]))
    above = speed > level
    if arrival:
        above, start = above[::-1], n - 1 - minimum
    else:
        start = max(minimum, event)
    run = np.convolve(above.astype(int), np.ones(persist, dtype=int))[persist - 1:]   # above at k..k+persist-1
    hits = np.flatnonzero(run[start:start + 2 * window + 1] == min(persist, n - start))
    j = start + int(hits[0]) if hits.size else start
    return n - 1 - j if arrival else j


def velocity_speed(palm, dt, smoothing):
    """Palm speed (m/s) as the magnitude of the moving-averaged velocity vector (per-sample finite
    differences, centred moving average over `smoothing` samples). Averaging the vector lets the tracker
    noise cancel; palm_speed averages the magnitudes, which keep the noise's bias (a resting hand shows
    about 1.1 x noise / dt whatever the smoothing)."""
    return np.linalg.norm(moving_average(np.gradient(np.asarray(palm, dtype=float), axis=0), smoothing),
                          axis=1) / dt


def velocity_noise(palm, dt, smoothing):
    """Standard deviation (m/s) of one component of velocity_speed's smoothed velocity that white position
    noise of noise_level(palm) would give: noise x the L2 norm of the central-difference-then-average filter
    / dt."""
    taps = np.convolve([0.5, 0.0, -0.5], np.ones(int(smoothing)) / int(smoothing))
    return noise_level(palm) * float(np.linalg.norm(taps)) / dt


def carried_speed(palm, dt, smoothing=DEFAULT_SMOOTHING, departure_fraction=DEFAULT_DEPARTURE_FRACTION,
                  arrival_fraction=DEFAULT_ARRIVAL_FRACTION, rest_factor=DEFAULT_REST_FACTOR,
                  rest_speed=DEFAULT_REST_SPEED):
    """The palm speed a carried hold is timed on (velocity_speed smoothed over noise_width) and its levels
    (departure, arrival): departure_fraction (grasp) / arrival_fraction (release) of the 95th-percentile
    speed + rest_factor x velocity_noise, and at least rest_speed (m/s) each. The object starts moving once
    the hand has clearly left (it is lifted off its support), and comes to rest as the hand comes nearly to
    rest: the arrival level is the lower one. rest_speed: a hand that holds an object on its support is not
    still, it drifts and adjusts its grip at up to about 1 cm/s; a level below that drift, which a fraction
    of a slow mover's speed on a low-noise tracker is (2-7 mm/s), times the drift instead of the lift."""
    width = noise_width(palm, smoothing)
    speed = velocity_speed(palm, dt, width)
    p95, floor = float(np.percentile(speed, 95)), rest_factor * velocity_noise(palm, dt, width)
    return speed, (max(departure_fraction * p95 + floor, rest_speed),
                   max(arrival_fraction * p95 + floor, rest_speed))


def carried_events(speed, levels, grasp, releases, window, persist):
    """GRASP / RELEASE candidates of a carried hold (closing event `grasp`, release events `releases`):
    the palm leaving the grasp dwell and arriving at the release dwell (dwell_departure, persisting for
    `persist` samples), on the speed and levels of carried_speed."""
    departure, arrival = levels
    t_grasp = dwell_departure(speed, grasp, window, departure, persist)
    return (np.array([t_grasp]),
            np.unique([dwell_departure(speed, r, window, arrival, persist, arrival=True, after=t_grasp + persist)
                       for r in releases]))


def find_holds(palm, finger_gap, dt, lam_gap=0.5, gap_smoothing=DEFAULT_GAP_SMOOTHING,
               gap_prominence=DEFAULT_GAP_PROMINENCE, smoothing=DEFAULT_SMOOTHING, dwell_speed=DEFAULT_DWELL_SPEED,
               event_window=DEFAULT_EVENT_WINDOW, event_fraction=DEFAULT_EVENT_FRACTION):
    """Grasp-hold-release cycles [(grasp, end, one_dwell, release)] (sample indices) from the finger gap and
    the palm; release is the opening event that lets go of the object (None when none was seen).

    grasp: a closing of the finger gap (an Eq. 2.7 event) within event_window seconds of a palm dwell
    (dwell_mask) at the instant it takes effect (gap_instant with event_fraction: a closing when it has
    completed, the hand closed, so at the object; an opening at its onset, the hand starting to let go; the
    fastest closing lies in the reach's deceleration, and a hand closing a quarter second earlier than the
    generator's demonstrator had lost its whole first cycle), after the palm has moved (a reach, at least event_window long) since the previous hold
    and, after a previous hold, after the hand opened again while moving (pre-shaping: an opening event
    while the palm moves), so the hand relaxing during the withdraw is no grasp. The hold ends at the next
    gap event that is not part of the closing itself: an opening near a dwell before the palm travelled
    means grasp and release share ONE dwell (squeeze, press, pick and put back) and `end` is that opening
    event, the release; otherwise the object is carried (Place) or manipulated (Chop, Saw) and the release
    lies before `end`: the first closing (the hand relaxing after letting go) or pre-shaping opening after
    the palm travelled and dwelt again (the object is put down somewhere: a second dwell run from
    event_window before the closing on, so a finger-gap noise event during the transport ends no hold), or
    the last sample. Openings near a dwell after the palm travelled (the fingers letting go of the object,
    or noise at a stroke's turning point) do not end the hold; the last of them before `end` is the
    release.
    """
    closing, opening = gap_events(finger_gap, lam_gap, gap_smoothing, gap_prominence)
    slow = dwell_mask(palm, dt, smoothing, dwell_speed)
    n, w = len(slow), int(round(event_window / dt))
    v_gap = gap_velocity(finger_gap, gap_smoothing)
    effect = {int(i): gap_instant(v_gap, i, event_fraction, closing=True) for i in closing}
    effect.update({int(i): gap_instant(v_gap, i, event_fraction, closing=False) for i in opening})

    def near_dwell(i):
        i = effect[i]
        return bool(np.any(slow[max(i - w, 0):i + w + 1]))
    preshapes = np.array([o for o in opening if not slow[o]], dtype=int)
    events = sorted([(int(i), False) for i in closing] + [(int(i), True) for i in opening])
    holds, start = [], 0
    while True:
        grasps = [i for i, is_opening in events if not is_opening and i > start and near_dwell(i)
                  and np.sum(~slow[start:i + 1]) >= w
                  and (not holds or np.any((preshapes > start) & (preshapes < i)))]
        if not grasps:
            return holds
        g = grasps[0]
        end, letting_go = None, None
        for i, is_opening in events:
            if i <= g:
                continue
            travelled = not np.all(slow[g:i + 1])
            around = slow[max(g - w, 0):i + 1]      # the grasp dwell (within w of the closing), then another?
            dwelt_again = np.count_nonzero(np.diff(around.astype(int)) == 1) + around[0] >= 2
            if is_opening and near_dwell(i) and not travelled:
                end = (i, True, i)
            elif travelled and dwelt_again and not (is_opening and near_dwell(i)):
                end = (i, False, letting_go)
            elif is_opening:
                letting_go = i
            if end is not None:
                break
        if end is None:
            if np.all(slow[g:]):
                return holds
            end = (n - 1, False, letting_go)
        holds.append((g,) + end)
        start = end[0]


class ManipulationSegmenter:
    """Algorithm 1 (recursive manipulation segmentation) over one palm trajectory.

    With memoize=True every SEGMENT(t_start, t_end) and FITDMP(t_start, t_end) is evaluated once;
    memoize=False is the literal recursion (exponential, for verification).  fit_calls counts DMP fits.
    """

    def __init__(self, palm, minima, maxima, memoize=True, min_segment=DEFAULT_MIN_SEGMENT,
                 min_extent=DEFAULT_MIN_EXTENT, n_basis=DEFAULT_N_BASIS, **dmp_kwargs):
        self.palm = np.asarray(palm, dtype=float)
        self.minima = [np.asarray(m, dtype=int) for m in minima]
        self.maxima = [np.asarray(m, dtype=int) for m in maxima]
        if len(self.minima) != self.palm.shape[1] or len(self.maxima) != self.palm.shape[1]:
            raise ValueError('need one minima and one maxima array per palm dimension')
        self.memoize = memoize
        self.min_segment = max(int(min_segment), 3)
        self.min_extent = float(min_extent)
        self.dmp_kwargs = dict(dmp_kwargs, n_basis=n_basis)
        self.fit_calls = 0
        self._fits = {}
        self._segments = {}

    def fit(self, t_start, t_end):
        """FITDMP: squared error of one DMP over samples t_start..t_end."""
        key = (t_start, t_end)
        if self.memoize and key in self._fits:
            return self._fits[key]
        self.fit_calls += 1
        err = segment_fit_error(self.palm[t_start:t_end + 1], **self.dmp_kwargs)
        if self.memoize:
            self._fits[key] = err
        return err

    def extent(self, t_start, t_end):
        """Spatial extent of samples t_start..t_end: the diagonal of their bounding box (m)."""
        return float(np.linalg.norm(np.ptp(self.palm[t_start:t_end + 1], axis=0)))

    def candidates(self, t_start, t_end):
        """Keys_c of Algorithm 1: per dimension the first minimum after the first maximum in the segment,
        skipped when it leaves a part shorter than min_segment samples, or spanning less than min_extent of
        the segment's extent."""
        lo, hi = t_start + self.min_segment - 1, t_end - self.min_segment + 1
        least = self.min_extent * self.extent(t_start, t_end)
        keys = []
        for mins, maxs in zip(self.minima, self.maxima):
            maxs = maxs[(maxs > t_start) & (maxs < t_end)]
            if maxs.size == 0:
                continue
            after = mins[(mins > maxs[0]) & (mins < t_end)]
            if after.size and lo <= after[0] <= hi and int(after[0]) not in keys and \
                    min(self.extent(t_start, after[0]), self.extent(after[0], t_end)) >= least:
                keys.append(int(after[0]))
        return keys

    def segment(self, t_start, t_end):
        """SEGMENT(t_start, t_end) -> (keys tuple, J_error)."""
        key = (t_start, t_end)
        if self.memoize and key in self._segments:
            return self._segments[key]
        keys, j_error = (), self.fit(t_start, t_end)
        for t_c in self.candidates(t_start, t_end):
            j_former = self.fit(t_start, t_c)
            keys_latter, j_latter = self.segment(t_c, t_end)
            if j_error > j_former + j_latter:
                j_error = j_former + j_latter
                keys = (t_c,) + keys_latter
        result = (keys, j_error)
        if self.memoize:
            self._segments[key] = result
        return result


def count_strokes(key_positions, max_cos=-0.5, min_fraction=0.25):
    """Strokes (back-and-forth movements) among the manipulation segments between key positions.

    A stroke is a pair of consecutive segments whose displacements point in opposite directions
    (cosine <= max_cos), each at least min_fraction of the largest segment displacement; pairs are taken
    greedily from the grasp on.  key_positions: (n + 2, 3) positions y(t_0) .. y(t_{n+1}).
    """
    d = np.diff(np.asarray(key_positions, dtype=float), axis=0)
    norms = np.linalg.norm(d, axis=1)
    if d.shape[0] < 2 or norms.max() == 0:
        return 0
    big = norms >= min_fraction * norms.max()
    strokes, j = 0, 0
    while j < d.shape[0] - 1:
        if big[j] and big[j + 1] and d[j] @ d[j + 1] <= max_cos * norms[j] * norms[j + 1]:
            strokes += 1
            j += 2
        else:
            j += 1
    return strokes


@dataclass
class SegmentationResult:
    """Best GRASP / RELEASE pair, manipulation key points, errors and one DMP per segment."""
    t_grasp: int
    t_release: int
    keys: tuple
    j_reach: float
    j_mani: float
    j_withdraw: float
    dmps: list
    bounds: list
    stamps: np.ndarray
    key_positions: np.ndarray
    lam: float
    grasp_candidates: tuple = ()
    release_candidates: tuple = ()
    pair_errors: dict = field(default_factory=dict)
    fit_calls: int = 0
    one_dwell: bool = False

    @property
    def j_whole(self):
        """J_whole = J_reach + J_manipulation + J_withdraw (eq. 2.10), squared m."""
        return self.j_reach + self.j_mani + self.j_withdraw

    @property
    def key_points(self):
        """t_0 = t_grasp, t_1..t_n, t_{n+1} = t_release (Sec. 2.3.4)."""
        return (self.t_grasp,) + tuple(self.keys) + (self.t_release,)

    @property
    def grasp_time(self):
        """Grasp time in s from the demonstration start."""
        return float(self.stamps[self.t_grasp] - self.stamps[0])

    @property
    def release_time(self):
        """Release time in s from the demonstration start."""
        return float(self.stamps[self.t_release] - self.stamps[0])

    @property
    def n_manipulation_segments(self):
        """Number of manipulation sub-movements between grasp and release."""
        return len(self.keys) + 1

    @property
    def stroke_count(self):
        """Strokes (back-and-forth reversals) of the manipulation key points."""
        return count_strokes(self.key_positions)


def check_demonstration(stamps, palm, finger_gap):
    """Validate and convert one processed demonstration; returns (stamps, palm, finger_gap, dt)."""
    stamps = np.asarray(stamps, dtype=float)
    palm = np.asarray(palm, dtype=float)
    finger_gap = np.asarray(finger_gap, dtype=float)
    if stamps.ndim != 1 or palm.ndim != 2 or palm.shape[1] != 3 or finger_gap.ndim != 1:
        raise ValueError(f'need stamps (N,), palm (N, 3), finger_gap (N,); got {stamps.shape}, '
                         f'{palm.shape}, {finger_gap.shape}')
    if not stamps.shape[0] == palm.shape[0] == finger_gap.shape[0]:
        raise ValueError('stamps, palm and finger_gap must have the same length')
    if stamps.shape[0] < 12:
        raise ValueError(f'demonstration too short: {stamps.shape[0]} samples')
    if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(palm)) and np.all(np.isfinite(finger_gap))):
        raise ValueError('demonstration contains NaN or inf')
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        raise ValueError('stamps must be strictly increasing')
    dt = float(np.median(steps))
    if np.max(np.abs(steps - dt)) > 0.5 * dt:
        raise ValueError('stamps must be (nearly) uniformly sampled; resample the demonstration first')
    return stamps, palm, finger_gap, dt


def hold_candidates(motion_minima, hold, window, count=3):
    """C_grasp, C_release of Eq. 2.8 around a carried hold (closing event g, end r, samples; find_holds):
    the first `count` minima of the palm motion after g - window and the last `count` up to r."""
    mins = np.asarray(motion_minima, dtype=int)
    g, r = hold
    return mins[mins > g - window][:count], mins[mins <= r][-count:]


def _describe_failure(finger_gap, closing, opening, holds, dt):
    gap = 1000.0 * np.asarray(finger_gap)
    span = f'finger gap {gap.min():.0f}-{gap.max():.0f} mm'
    if closing.size == 0:
        return f'the finger gap never closes ({span}): no grasp; is the hand tracked, or the gap signal flat?'
    if not holds:
        times = ', '.join(f'{k * dt:.2f}' for k in closing[:4])
        return (f'the finger gap closes (t = {times} s) but never while the palm dwells, or never opens again '
                f'after it ({span}): no grasp-hold-release')
    return f'grasp and release candidates around the hold at t = {holds[0][0] * dt:.2f}..{holds[0][1] * dt:.2f} s ' \
           f'are too close to the ends of the demonstration or to each other ({span})'


def segment_demonstration(stamps, palm, finger_gap, lam=0.5, lam_gap=None, n_basis=DEFAULT_N_BASIS,
                          smoothing=DEFAULT_SMOOTHING, prominence=DEFAULT_PROMINENCE, depth=DEFAULT_DEPTH,
                          min_extent=DEFAULT_MIN_EXTENT, gap_smoothing=DEFAULT_GAP_SMOOTHING,
                          gap_prominence=DEFAULT_GAP_PROMINENCE,
                          min_segment_time=DEFAULT_MIN_SEGMENT_TIME, dwell_window=DEFAULT_DWELL_WINDOW,
                          n_candidates=3, dwell_speed=DEFAULT_DWELL_SPEED, event_window=DEFAULT_EVENT_WINDOW,
                          event_fraction=DEFAULT_EVENT_FRACTION, departure_fraction=DEFAULT_DEPARTURE_FRACTION,
                          arrival_fraction=DEFAULT_ARRIVAL_FRACTION, rest_factor=DEFAULT_REST_FACTOR,
                          rest_speed=DEFAULT_REST_SPEED, noise_prominence=DEFAULT_NOISE_PROMINENCE, hold=None,
                          **dmp_kwargs):
    """Segment one demonstration (Sec. 2.3.3) and fit the n + 3 DMPs of the result (Sec. 2.3.4).

    GRASP and RELEASE belong to `hold` (closing event, end, one_dwell, release opening event or None;
    find_holds) when given (split_repetitions finds it on the whole recording), else to the first hold
    find_holds finds. A one-dwell hold: the grasp is the closing's instant and the release the release
    opening's instant (gap_instant), with no manipulation sub-movement between them. A carried object: the
    palm leaving the grasp dwell and arriving at the release dwell (dwell_departure), Algorithm 1 between
    them. Without a release opening, Eq. 2.10 over the palm-motion minima before the hold's end. Without a hold, the
    candidates of Eq. 2.8 around the first closing and the last opening maximum of s_gap, chosen by
    Eq. 2.10. Raises ValueError naming the
    cause when no valid GRASP / RELEASE pair exists.
    """
    stamps, palm, finger_gap, dt = check_demonstration(stamps, palm, finger_gap)
    n = palm.shape[0]
    s_palm = motion_reference(palm, lam, smoothing)
    # an extremum of s^i = lam v^2 + ... must stand out of the velocity noise: sqrt(s^i) ~ sqrt(lam) |v^i|
    minima, maxima = palm_extrema(s_palm, prominence, depth,
                                  noise_prominence * np.sqrt(lam) * motion_noise(palm, smoothing))
    lam_gap = DEFAULT_LAM_GAP if lam_gap is None else lam_gap
    closing, opening = gap_events(finger_gap, lam_gap, gap_smoothing, gap_prominence)
    holds = [tuple(hold)] if hold is not None else find_holds(
        palm, finger_gap, dt, lam_gap, gap_smoothing, gap_prominence, smoothing, dwell_speed, event_window,
        event_fraction)
    one_dwell = bool(holds and holds[0][2])
    motion = palm_motion(s_palm, dwell_window)
    motion_minima = local_minima(motion, prominence * float(np.max(motion)))
    min_segment = max(DEFAULT_MIN_SEGMENT, int(round(min_segment_time / dt)) + 1)
    if holds:
        g, end, _, letting_go = holds[0]
        w = int(round(event_window / dt))
        releases = [letting_go] if letting_go is not None else hold_candidates(motion_minima, (g, end), w,
                                                                               n_candidates)[1]
        if one_dwell:   # grasp and release share one dwell: the finger-gap events (the palm does not move)
            v_gap = gap_velocity(finger_gap, gap_smoothing)
            c_grasp = np.array([gap_instant(v_gap, g, event_fraction, closing=True)])
            c_release = np.array([gap_instant(v_gap, letting_go, event_fraction, closing=False)]) \
                if letting_go is not None else np.asarray(releases, dtype=int)
        else:           # carried: the palm leaving the grasp dwell / arriving at the release dwell
            speed, levels = carried_speed(palm, dt, smoothing, departure_fraction, arrival_fraction, rest_factor,
                                          rest_speed)
            c_grasp, c_release = carried_events(speed, levels, g, releases, w, min_segment)
            if not np.any(c_release >= c_grasp[0] + min_segment - 1):
                # a finger-gap event during the transport (noise) ended the hold or posed as the letting go:
                # the arrivals before the first palm-motion minima after the grasp instead, chosen by Eq. 2.10
                after = motion_minima[motion_minima > c_grasp[0] + min_segment][:n_candidates]
                c_release = carried_events(speed, levels, g, after, w, min_segment)[1]
    else:
        c_grasp, c_release = grasp_release_candidates(motion_minima, closing, opening, n_candidates)
    seg = ManipulationSegmenter(palm, minima, maxima, min_segment=min_segment, min_extent=min_extent,
                                n_basis=n_basis, **dmp_kwargs)
    m = seg.min_segment
    pair_errors = {}
    best = None
    for t_g in c_grasp:
        for t_r in c_release:
            if t_g < m - 1 or t_r > n - m or t_r - t_g < m - 1:
                continue
            j_reach, j_withdraw = seg.fit(0, t_g), seg.fit(t_r, n - 1)
            # one dwell: the palm rests on the object from grasp to release, no sub-movement (Algorithm 1 not run)
            keys, j_mani = ((), seg.fit(t_g, t_r)) if one_dwell else seg.segment(t_g, t_r)
            pair_errors[(int(t_g), int(t_r))] = j_reach + j_mani + j_withdraw
            if best is None or pair_errors[(int(t_g), int(t_r))] < best[0]:
                best = (pair_errors[(int(t_g), int(t_r))], int(t_g), int(t_r), keys, j_reach, j_mani,
                        j_withdraw)
    if best is None:
        raise ValueError(f'no valid GRASP/RELEASE pair (grasp candidates {c_grasp.tolist()}, release '
                         f'candidates {c_release.tolist()}): '
                         + _describe_failure(finger_gap, closing, opening, holds, dt))
    _, t_g, t_r, keys, j_reach, j_mani, j_withdraw = best
    points = (0, t_g) + tuple(keys) + (t_r, n - 1)
    bounds = list(zip(points[:-1], points[1:]))
    dmps = [DMP(3, n_basis=n_basis, **dmp_kwargs).imitate(np.arange(b - a + 1) * dt, palm[a:b + 1])
            for a, b in bounds]
    return SegmentationResult(t_grasp=t_g, t_release=t_r, keys=tuple(keys), j_reach=j_reach,
                              j_mani=j_mani, j_withdraw=j_withdraw, dmps=dmps, bounds=bounds,
                              stamps=stamps, key_positions=palm[list(points[1:-1])].copy(),
                              lam=float(lam), grasp_candidates=tuple(c_grasp.tolist()),
                              release_candidates=tuple(c_release.tolist()), pair_errors=pair_errors,
                              fit_calls=seg.fit_calls, one_dwell=one_dwell)


def split_repetitions(stamps, palm, finger_gap, lam=0.5, lam_gap=DEFAULT_LAM_GAP, smoothing=DEFAULT_SMOOTHING,
                      gap_smoothing=DEFAULT_GAP_SMOOTHING, gap_prominence=DEFAULT_GAP_PROMINENCE,
                      dwell_window=DEFAULT_DWELL_WINDOW, dwell_speed=DEFAULT_DWELL_SPEED,
                      event_window=DEFAULT_EVENT_WINDOW, event_fraction=DEFAULT_EVENT_FRACTION):
    """Back-to-back repetitions of a task in one demonstration: [(a, b, hold)], a..b an inclusive sample
    range and hold (closing event, end, one_dwell, release opening or None; find_holds) relative to a, or
    None when no hold was found.

    Every hold (find_holds) is one repetition; between the release of one hold and the grasp of the next,
    the boundary (withdraw / reach) is the minimum of the palm motion (palm_motion) in the middle half of
    that interval, where the hand turns from withdrawing to reaching.
    """
    stamps, palm, finger_gap, dt = check_demonstration(stamps, palm, finger_gap)
    holds = find_holds(palm, finger_gap, dt, lam_gap, gap_smoothing, gap_prominence, smoothing, dwell_speed,
                       event_window, event_fraction)
    motion = palm_motion(motion_reference(palm, lam, smoothing), dwell_window)
    cuts = []
    for (_, r, _, _), (g, _, _, _) in zip(holds[:-1], holds[1:]):
        a, b = r + (g - r) // 4, g - (g - r) // 4
        cuts.append(a + int(np.argmin(motion[a:b + 1])))
    starts, ends = [0] + cuts, cuts + [palm.shape[0] - 1]
    if not holds:
        return [(0, ends[-1], None)]
    return [(a, b, (g - a, r - a, one, None if o is None else o - a))
            for a, b, (g, r, one, o) in zip(starts, ends, holds)]


SPLIT_KEYS = ('lam', 'lam_gap', 'smoothing', 'gap_smoothing', 'gap_prominence', 'dwell_window', 'dwell_speed',
              'event_window', 'event_fraction')


def segment_repetitions(stamps, palm, finger_gap, **kwargs):
    """split_repetitions, then segment_demonstration on every repetition with its hold.

    Returns (found, failed): found = [(a, b, result)] of the repetitions that segment, result indices
    relative to a; failed = [(a, b, reason)] of those that do not, so one bad repetition does not lose the
    others. Raises ValueError only when none segments. kwargs go to both (each takes the ones it knows)."""
    split = {k: v for k, v in kwargs.items() if k in SPLIT_KEYS}
    found, failed = [], []
    for a, b, hold in split_repetitions(stamps, palm, finger_gap, **split):
        part = slice(a, b + 1)
        try:
            found.append((a, b, segment_demonstration(stamps[part], palm[part], finger_gap[part], hold=hold,
                                                      **kwargs)))
        except ValueError as exc:
            failed.append((a, b, str(exc)))
    if not found:
        raise ValueError(failed[0][2] if len(failed) == 1 else 'no repetition segments: ' + '; '.join(
            f'{repetition_span(stamps, a, b)}: {reason}' for a, b, reason in failed))
    return found, failed


def repetition_span(stamps, a, b):
    """'repetition at 12.3-20.1 s': where frames a..b lie in the demonstration, for messages."""
    return f'repetition at {stamps[a] - stamps[0]:.1f}-{stamps[b] - stamps[0]:.1f} s'
