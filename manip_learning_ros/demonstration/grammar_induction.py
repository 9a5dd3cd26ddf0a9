"""Action grammar induction from learned DMPs (thesis Sec. 2.4.4, Fig. 2.8).

1. Features: each DMP's learned parameters, the weights of all Cartesian dimensions concatenated into one
   vector, scaled to unit length, and the unit direction of its movement g - y0.  Unscaled weights are
   dominated by magnitude: the first / last manipulation segment also holds the grasp / release dwell and
   its weights are several times larger than a stroke's, so k-means would split those off instead of
   separating stretching from contraction; the direction term separates the two stroke halves.
2. PCA (numpy SVD of the centred features) to a low-dimensional space (2-D as in Fig. 2.8a), fitted on
   the manipulation DMPs that are clustered (all DMPs are projected into it for the figure).
3. K-means with multiple seeded restarts (k-means++ initialisation, the lowest inertia wins).
   Reach and Withdraw are the first and last DMP of every demonstration (their phases are known from
   the segmentation); the manipulation DMPs of all demonstrations are clustered into two groups,
   named <Task>1 (the group of the first manipulation DMP of the first demonstration) and <Task>2.
4. Grammar induction over the label sequences: a small digram-compression algorithm in the spirit of
   Sequitur / Re-Pair with a repetition (loop) generalisation, iterated until nothing changes:
     a. every run of >= 2 copies of a symbol a becomes a loop nonterminal L -> a L | a (the same L for
        every run of a; a run of L is L);
     b. the most frequent digram (non-overlapping count over all sequences, ties by first occurrence)
        occurring at least twice becomes a new rule N -> a b and is replaced everywhere.
   The distinct compressed sequences are the alternatives of S; an alternative that equals another one
   except for a single a where the other has a's loop L is dropped (a is in L's language).  Finally every
   non-recursive rule used by a single rule is expanded in place and the remaining nonterminals are
   renamed X, Y, Z, ...
   For "Reach Chop1 Chop2 Chop1 Chop2 ... Withdraw" this gives S -> Reach X Withdraw,
   X -> Chop1 Chop2 X | Chop1 Chop2.
"""
from collections import Counter
from dataclasses import dataclass

import numpy as np

REACH, WITHDRAW = 'Reach', 'Withdraw'


def dmp_features(dmps):
    """One feature vector per DMP (m, n_basis * D + D): its weights concatenated over the dimensions,
    scaled to unit length, followed by the unit direction of its displacement g - y0."""
    if len(dmps) == 0:
        raise ValueError('no DMPs given')
    feats = []
    for d in dmps:
        w = np.asarray(d.weights, dtype=float).T.reshape(-1)
        move = np.asarray(d.goal, dtype=float) - np.asarray(d.y0, dtype=float)
        feats.append(np.concatenate([w / max(np.linalg.norm(w), 1e-12),
                                     move / max(np.linalg.norm(move), 1e-12)]))
    if len({f.shape for f in feats}) != 1:
        raise ValueError('all DMPs need the same number of basis functions and dimensions')
    return np.vstack(feats)


@dataclass(eq=False)
class PCA:
    """Principal components of a feature matrix (numpy SVD)."""
    mean: np.ndarray
    components: np.ndarray   # (k, d)
    explained_variance_ratio: np.ndarray

    @classmethod
    def fit(cls, x, n_components=2):
        """Principal components of x (m, d): the n_components leading directions and the mean (2.4.4)."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[0] < 2 or not np.all(np.isfinite(x)):
            raise ValueError(f'PCA needs a finite (m >= 2, d) matrix, got shape {x.shape}')
        k = min(int(n_components), x.shape[0], x.shape[1])
        if k < 1:
            raise ValueError('n_components must be >= 1')
        mean = x.mean(axis=0)
        _, sv, vt = np.linalg.svd(x - mean, full_matrices=False)
        var = sv ** 2
        ratio = var / var.sum() if var.sum() > 0 else np.zeros_like(var)
        return cls(mean=mean, components=vt[:k], explained_variance_ratio=ratio[:k])

    def transform(self, x):
        """Coordinates (m, n_components) of x (m, d) in the principal components."""
        return (np.asarray(x, dtype=float) - self.mean) @ self.components.T


def kmeans(x, k, n_restarts=10, seed=0, max_iter=100):
    """K-means with k-means++ initialisation and n_restarts seeded restarts -> (labels, centres, inertia)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or not np.all(np.isfinite(x)):
        raise ValueError('k-means needs a finite (m, d) matrix')
    if not 1 <= k <= x.shape[0]:
        raise ValueError(f'k must be in [1, {x.shape[0]}], got {k}')
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(max(int(n_restarts), 1)):
        centres = x[[rng.integers(x.shape[0])]]
        while centres.shape[0] < k:
            d2 = np.min(((x[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
            p = d2 / d2.sum() if d2.sum() > 0 else np.full(x.shape[0], 1.0 / x.shape[0])
            centres = np.vstack([centres, x[rng.choice(x.shape[0], p=p)]])
        labels = None
        for _ in range(max_iter):
            d2 = ((x[:, None, :] - centres[None]) ** 2).sum(-1)
            new = np.argmin(d2, axis=1)
            if labels is not None and np.array_equal(new, labels):
                break
            labels = new
            centres = np.vstack([x[labels == j].mean(0) if np.any(labels == j) else centres[j]
                                 for j in range(k)])
        inertia = float(((x - centres[labels]) ** 2).sum())
        if best is None or inertia < best[2] - 1e-12:
            best = (labels, centres, inertia)
    return best


@dataclass(eq=False)
class PrimitiveLabels:
    """Clustering of the DMPs of several demonstrations (Fig. 2.8a)."""
    sequences: list          # one label sequence per demonstration
    points: np.ndarray       # (m, n_components) PCA coordinates of all DMPs, demonstration order
    labels: list             # (m,) label of every DMP
    pca: PCA


def label_primitives(demonstrations, task='Chop', n_components=2, n_restarts=10, seed=0):
    """Label the DMPs of demonstrations (each a list: reach, manipulation..., withdraw) (Sec. 2.4.4)."""
    if len(demonstrations) == 0:
        raise ValueError('no demonstrations given')
    if any(len(d) < 3 for d in demonstrations):
        raise ValueError('every demonstration needs reach, >= 1 manipulation and withdraw DMPs')
    dmps = [d for demo in demonstrations for d in demo]
    feats = dmp_features(dmps)
    phase = np.concatenate([[0] + [1] * (len(d) - 2) + [2] for d in demonstrations])
    mani = np.flatnonzero(phase == 1)
    pca = PCA.fit(feats[mani] if len(mani) >= 2 else feats, n_components)
    points = pca.transform(feats)
    names = np.empty(len(dmps), dtype=object)
    names[phase == 0], names[phase == 2] = REACH, WITHDRAW
    if len(mani) == 1:
        names[mani] = f'{task}1'
    else:
        groups, _, _ = kmeans(points[mani], 2, n_restarts=n_restarts, seed=seed)
        first = groups[0]
        names[mani] = [f'{task}1' if g == first else f'{task}2' for g in groups]
    labels = names.tolist()
    sequences, i = [], 0
    for demo in demonstrations:
        sequences.append(labels[i:i + len(demo)])
        i += len(demo)
    return PrimitiveLabels(sequences=sequences, points=points, labels=labels, pca=pca)


@dataclass(eq=False)
class Grammar:
    """Context-free grammar: rules {nonterminal: [alternative tuples]}, start symbol 'S'."""
    rules: dict
    start: str = 'S'

    def __str__(self):
        return '\n'.join(f'{lhs} -> ' + ' | '.join(' '.join(alt) for alt in alts)
                         for lhs, alts in self.rules.items())

    def accepts(self, sequence):
        """True if the grammar derives exactly this terminal sequence (no epsilon / left recursion)."""
        seq = tuple(sequence)
        memo = {}

        def ends(symbol, i):
            if symbol not in self.rules:
                return {i + 1} if i < len(seq) and seq[i] == symbol else set()
            if (symbol, i) in memo:
                return memo[(symbol, i)]
            memo[(symbol, i)] = set()
            out = set()
            for alt in self.rules[symbol]:
                positions = {i}
                for sym in alt:
                    positions = set().union(*(ends(sym, p) for p in positions)) if positions else set()
                out |= positions
            memo[(symbol, i)] = out
            return out

        return len(seq) in ends(self.start, 0)

    def sample(self, rng, max_depth=30):
        """A random terminal sequence derived from S (recursion cut at max_depth by the shortest alt)."""
        def expand(symbol, depth):
            if symbol not in self.rules:
                return [symbol]
            alts = self.rules[symbol]
            alt = min(alts, key=len) if depth >= max_depth else alts[rng.integers(len(alts))]
            return [t for s in alt for t in expand(s, depth + 1)]
        return expand(self.start, 0)


def _digram_counts(sequences):
    counts, first = Counter(), {}
    for si, seq in enumerate(sequences):
        i = 0
        while i < len(seq) - 1:
            pair = (seq[i], seq[i + 1])
            counts[pair] += 1
            first.setdefault(pair, (si, i))
            # non-overlapping: "a a a" counts (a, a) once
            i += 2 if i + 2 < len(seq) and seq[i + 2] == seq[i + 1] == seq[i] else 1
    return counts, first


def _replace_digram(seq, pair, nt):
    out, i = [], 0
    while i < len(seq):
        if i < len(seq) - 1 and (seq[i], seq[i + 1]) == pair:
            out.append(nt)
            i += 2
        else:
            out.append(seq[i])
            i += 1
    return out


def _collapse_runs(seq, loops, rules, fresh):
    """Step a: runs of >= 2 equal symbols -> loop nonterminal (one per symbol)."""
    out, i, changed = [], 0, False
    while i < len(seq):
        j = i
        while j < len(seq) and seq[j] == seq[i]:
            j += 1
        sym = seq[i]
        if sym in loops.values():   # already a loop nonterminal: L L == L
            out.append(sym)
            changed |= j - i > 1
        elif j - i >= 2:
            if sym not in loops:
                nt = fresh()
                loops[sym] = nt
                rules[nt] = [(sym, nt), (sym,)]
            out.append(loops[sym])
            changed = True
        else:
            out.extend(seq[i:j])
        i = j
    return out, changed


def induce_grammar(sequences):
    """Induce a context-free grammar from label sequences (see module docstring)."""
    seqs = [list(s) for s in sequences]
    if not seqs or any(len(s) == 0 for s in seqs):
        raise ValueError('need at least one non-empty label sequence')
    if any(str(t).startswith('_N') or t == 'S' for s in seqs for t in s):
        raise ValueError("terminal labels must not be 'S' or start with '_N'")
    rules, loops, counter = {}, {}, [0]

    def fresh():
        counter[0] += 1
        return f'_N{counter[0]}'

    while True:
        changed = False
        for k, seq in enumerate(seqs):
            seqs[k], c = _collapse_runs(seq, loops, rules, fresh)
            changed |= c
        counts, first = _digram_counts(seqs)
        repeated = [p for p, c in counts.items() if c >= 2]
        if repeated:
            pair = max(repeated, key=lambda p: (counts[p], -first[p][0], -first[p][1]))
            nt = fresh()
            rules[nt] = [pair]
            seqs = [_replace_digram(s, pair, nt) for s in seqs]
            changed = True
        if not changed:
            break
    alternatives = []
    for s in seqs:
        if tuple(s) not in alternatives:
            alternatives.append(tuple(s))
    alternatives = [a for a in alternatives
                    if not any(b != a and _subsumes(b, a, loops) for b in alternatives)]
    rules = {'S': alternatives, **rules}
    return Grammar(_rename(_inline(rules)))


def _subsumes(general, specific, loops):
    """True if `general` equals `specific` except for loops L standing where `specific` has L's symbol."""
    return len(general) == len(specific) and all(
        g == s or loops.get(s) == g for g, s in zip(general, specific))


def _references(rules):
    """{nonterminal: set of rules (lhs) that use it}."""
    refs = {nt: set() for nt in rules}
    for lhs, alts in rules.items():
        for alt in alts:
            for sym in alt:
                if sym in rules:
                    refs[sym].add(lhs)
    return refs


def _inline(rules):
    """Expand every non-recursive single-alternative rule used by exactly one other rule."""
    rules = {k: [tuple(a) for a in v] for k, v in rules.items()}
    while True:
        refs = _references(rules)
        target = next((nt for nt in rules if nt != 'S' and len(rules[nt]) == 1 and len(refs[nt]) == 1
                       and nt not in refs[nt] and not any(nt in a for a in rules[nt])), None)
        if target is None:
            return rules
        body = rules.pop(target)[0]
        parent = next(iter(refs[target]))
        rules[parent] = [tuple(t for sym in alt for t in (body if sym == target else (sym,)))
                         for alt in rules[parent]]


def _rename(rules):
    """Rename the internal nonterminals X, Y, Z, W, X5, ... in order of first appearance from S."""
    order, queue = [], ['S']
    while queue:
        lhs = queue.pop(0)
        for alt in rules[lhs]:
            for sym in alt:
                if sym in rules and sym != 'S' and sym not in order:
                    order.append(sym)
                    queue.append(sym)
    base = ['X', 'Y', 'Z', 'W']
    names = {nt: (base[i] if i < len(base) else f'X{i + 1}') for i, nt in enumerate(order)}
    names['S'] = 'S'

    def ren(sym):
        return names.get(sym, sym)
    return {names[lhs]: [tuple(ren(s) for s in alt) for alt in alts]
            for lhs, alts in rules.items() if lhs in names}
