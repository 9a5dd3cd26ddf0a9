"""The README's 'Use it as a library' example runs as printed and does what its comments say."""
import os
import re

import numpy as np

README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'README.md')


def test_library_example_runs_as_written():
    text = open(README).read()
    section = text[text.index('## Use it as a library'):]
    code = re.search(r'```python\n(.*?)```', section, re.S).group(1)
    scope = {}
    exec(compile(code, 'README.md', 'exec'), scope)
    y, t2, y2 = scope['y'], scope['t2'], scope['y2']
    assert t2[-1] == 3.0 and np.all(np.diff(t2) <= 0.01 + 1e-12)
    assert np.linalg.norm(y2[-1] - (y[-1] + [0.1, 0.0, 0.0])) < 1e-3
    assert scope['mean'].shape == (7, 3) and scope['var'].shape == (7, 3)
    assert np.allclose(scope['mean'][0], y[0], atol=1e-3)
