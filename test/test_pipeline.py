"""The whole graph end to end (stages 1-6 of `make demo`) over DDS, with the coactive service crashed and
restarted between the feedback and the sequential task: the measured outcomes are checked, not only that
messages arrived."""
import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.integration

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_demonstration_to_execution_with_a_crash(tmp_path):
    report = tmp_path / 'report'
    run = subprocess.run([sys.executable, os.path.join(ROOT, 'scripts', 'demo.py'), '--report', str(report),
                          '--crash', 'coactive_feedback'], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    summary = json.loads((report / 'summary.json').read_text())
    m = summary['measured']
    assert not summary['failed'] and len(summary['lines']) == 7, summary['lines']
    # chapter 2: the segmentation found the demonstrated strokes, the executed path reaches the moved object
    assert m['learn']['strokes'] == m['learn']['demonstrated_strokes']
    assert abs(m['learn']['grasp_time_s'] - m['learn']['true_grasp_time_s']) < 0.2
    assert m['generate']['grasp_error_m'] < 0.01 and m['generate']['rms_error_m'] < 0.02
    # chapter 3: the imitation hits the bowl, the adaptations do not; after "around" feedback: around
    for stage in ('stage4_adapted', 'stage5_after_feedback'):
        assert m[stage]['imitation_clearance_m'] < 0 <= m[stage]['adapted_clearance_m'] + 1e-6
        assert not [c for c in m[stage]['contacts'] if c.endswith('-bowl')]
    assert m['stage5_after_feedback']['side'] == 'around'
    assert m['crash']['weights_kept'] and m['crash']['iteration_after'] == m['crash']['iteration_before'] >= 1
    # chapter 4: the microwave door ends open as perceived by the sim
    assert m['sequence']['success'] and m['sequence']['door_angle_rad'] >= 1.45
    for name in ('summary.md', 'run.mcap', 'stage3_chop.png', 'stage4_adapted.png', 'stage5_after_feedback.png'):
        assert (report / name).stat().st_size > 0, name
