"""The suite's ROS_HOME (test/conftest.py): the nodes' per-user files, gone with the run."""

import os
import pathlib
import subprocess
import sys

import pytest

pytestmark = pytest.mark.environment

CONFTEST = pathlib.Path(__file__).resolve().parents[1] / 'conftest.py'


def test_a_test_process_leaves_no_ros_home_behind(tmp_path):
    """
    Each pytest process (each xdist worker) made a ROS_HOME and left it in /tmp.

    Every run of `make test` left half a dozen folders of ros2 logs (281 of them on this
    machine after a day's runs). The folder now goes when the process ends.
    """
    tmp = tmp_path / 'tmp'
    tmp.mkdir()
    # what the nodes write there: a log folder, the default map's folder
    code = ('import os, runpy; runpy.run_path({!r}); home = os.environ["ROS_HOME"]; '
            'os.makedirs(os.path.join(home, "log")); '
            'open(os.path.join(home, "log", "python_1.log"), "w").write("a log line"); '
            'print(home)').format(str(CONFTEST))
    done = subprocess.run([sys.executable, '-c', code], env=dict(os.environ, TMPDIR=str(tmp)),
                          capture_output=True, text=True, timeout=60, check=True)
    home = done.stdout.split()[-1]
    assert home.startswith(str(tmp)), (home, done.stderr)
    assert not os.listdir(tmp), os.listdir(tmp)
