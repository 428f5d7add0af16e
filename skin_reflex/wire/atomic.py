"""
Files written whole or not at all: a temporary file beside the target, then a rename.

A crash, a full disk or Ctrl-C part-way leaves the old file as it was (and at most a
temporary ``.<name>.XXXXXXXX`` beside it, which ``SensoryMotorMap.remove_temporary_files``
clears for maps).
"""

import os
import tempfile


def write_text(path, text):
    """Write text to path atomically, with the permissions a plain open would give."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', dir=directory)
    try:
        # mkstemp makes it private (0600); the file is one like any other (umask)
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, 'w', encoding='utf-8') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
