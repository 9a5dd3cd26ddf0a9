"""Point the ROS message wheels' exported CMake files at this machine's Python and numpy headers.

The ros-jazzy-* wheels were built in a manylinux container; their <pkg>__rosidl_generator_py targets list
/opt/python/cp311-cp311/... include folders that do not exist here, so CMake's generate step fails for any
package that depends on them. This rewrites those paths inside the virtual environment only (idempotent).
"""
import glob
import os
import re
import sys
import sysconfig

import numpy

PATTERNS = [
    (re.compile(r'/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include'),
     numpy.get_include()),
    (re.compile(r'/opt/python/cp3\d+-cp3\d+/include/python3\.\d+'), sysconfig.get_paths()['include']),
]


def main(prefix):
    changed = 0
    for path in glob.glob(os.path.join(prefix, 'share', '*', 'cmake', '*.cmake')):
        with open(path, encoding='utf-8') as fh:
            text = fh.read()
        new = text
        for pattern, replacement in PATTERNS:
            new = pattern.sub(replacement, new)
        if new != text:
            with open(path, 'w', encoding='utf-8') as fh:
                fh.write(new)
            changed += 1
    print(f'fix_ros_wheel_cmake: rewrote {changed} CMake files under {prefix}')


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else sys.prefix)
