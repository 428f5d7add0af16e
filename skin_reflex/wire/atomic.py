"""
Files written whole or not at all: a temporary file beside the target, then a rename.

A crash, a full disk or Ctrl-C part-way leaves the old file as it was (and at most a
temporary ``.<name>.XXXXXXXX`` beside it, which ``SensoryMotorMap.remove_temporary_files``
clears for maps). Only a new file or a regular one is written: never a FIFO, a device
or a directory, and never what the caller says must be kept.
"""

import os
import stat
import tempfile

from skin_reflex.wire.untrusted import kind_of


def check_target(path, keep=()):
    """
    Raise OSError unless path may be written: a new file, or a regular file to replace.

    A FIFO, a device or a directory there is never replaced by a rename (as root, a
    device node would become a regular file). ``keep``: (path, what it is) that must
    never be written over (the map file, the robot's URDF), whatever name reaches them.
    """
    if os.path.lexists(path):
        try:
            mode = os.stat(path).st_mode
        except OSError as err:
            raise OSError(f'{path}: {err.strerror}: not written') from None
        if not stat.S_ISREG(mode):
            raise OSError(f'{path} is {kind_of(mode)}, not a regular file: not written over')
    for other, what in keep:
        if other and (os.path.realpath(other) == os.path.realpath(path) or (
                os.path.exists(other) and os.path.exists(path)
                and os.path.samefile(other, path))):
            raise OSError(f'{path} is {what}: never written over')


def write_text(path, text, keep=()):
    """
    Write text to path atomically, with the permissions a plain open would give.

    ``keep``: as check_target, which is asked first.
    """
    path = os.fspath(path)
    check_target(path, keep)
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
