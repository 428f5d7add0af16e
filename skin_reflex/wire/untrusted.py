"""
Reading the files the package is given as untrusted: robot URDFs, skin models, maps, poses.

A path may name anything: a FIFO (a plain ``open`` waits for a writer for ever), a
device (``/dev/zero`` never ends), a directory, a file of gigabytes, bytes that are no
text. Only a regular file is read, opened without waiting and checked on the opened
descriptor; its size is bounded; it is decoded as UTF-8, or as its XML declaration says.
Each refusal is one ``error`` saying what the file is and why not.
"""

import codecs
import os
import re
import stat

MAX_FILE_BYTES = 64 * 1024 * 1024
_XML_DECLARATION = re.compile(rb'^\s*<\?xml[^>]*\bencoding\s*=\s*["\']([A-Za-z0-9._-]+)["\']')
_KINDS = ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a FIFO'),
          (stat.S_ISCHR, 'a character device'), (stat.S_ISBLK, 'a block device'),
          (stat.S_ISSOCK, 'a socket'))


def kind_of(mode):
    """Return what a file of this st_mode is, in words ('a regular file', 'a FIFO', ...)."""
    if stat.S_ISREG(mode):
        return 'a regular file'
    return next((name for test, name in _KINDS if test(mode)), 'not a regular file')


def read_bytes(path, what, error=ValueError, max_bytes=MAX_FILE_BYTES):
    """Return the bytes of a regular file of at most max_bytes, or raise ``error``."""
    if not path:
        raise error(f'no {what} given (an empty path)')
    try:
        # O_NONBLOCK: opening a FIFO does not wait for a writer; fstat then refuses it
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
    except OSError as err:
        raise error(f'cannot read {what} {path}: {err.strerror}') from None
    try:
        status = os.fstat(fd)
        mode, size = status.st_mode, status.st_size
        if not stat.S_ISREG(mode):
            raise error(f'{what} {path} is {kind_of(mode)}, not a regular file: not read')
        if size > max_bytes:
            raise error(f'{what} {path} is {size} bytes, more than the {max_bytes} allowed')
        os.set_blocking(fd, True)
        chunks, total = [], 0
        while total <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as err:
        raise error(f'cannot read {what} {path}: {err.strerror}') from None
    finally:
        os.close(fd)
    if total > max_bytes:      # it grew while read
        raise error(f'{what} {path} is larger than the {max_bytes} bytes allowed')
    return b''.join(chunks)


def decode_text(data, what, error=ValueError):
    """Return bytes as text: UTF-8, or the encoding an XML declaration names."""
    match = _XML_DECLARATION.match(data[:200])
    encoding = match.group(1).decode('ascii') if match else 'utf-8'
    try:
        codecs.lookup(encoding)
    except LookupError:
        raise error(f'{what} declares the encoding {encoding!r}, which is not known') from None
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise error(f'{what} is not {encoding} text: {err}') from None


def read_text(path, what, error=ValueError, max_bytes=MAX_FILE_BYTES):
    """Return the text of a regular file (see read_bytes and decode_text), or raise error."""
    return decode_text(read_bytes(path, what, error, max_bytes), f'{what} {path}', error)
