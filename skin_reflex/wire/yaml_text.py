"""
Reading the YAML the package is given (maps, poses, touch scripts, messages), with limits.

Every text the nodes parse may come from a faulty device or an attacker: it is refused,
with a reason, when it is larger than ``max_bytes``, nests deeper than ``max_depth``
(``'[' * 2000`` would end PyYAML's composer in a RecursionError) or uses aliases (a
"billion laughs" of 450 bytes expands into millions of nodes). The loader checks both as
it composes, in one pass, after a scan of the brackets.

Where PyYAML has libyaml (its wheels, Ubuntu's python3-yaml), the text is scanned and
parsed by libyaml's C parser, and composed by PyYAML's own composer, where the limits are
checked: the same documents, the same refusals, in a fraction of the time. A map server
publishes its tile's info (a YAML text with every unit's id) ten times a second, and the
mixer reads it beside its 1 kHz loop, which waits for the GIL meanwhile.
``dump_yaml_text`` writes with libyaml's emitter there, the same text as PyYAML's.
"""

import re

import numpy as np
from skin_reflex.wire.untrusted import read_bytes
import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

LIBYAML = bool(getattr(yaml, '__with_libyaml__', False))
if LIBYAML:
    from yaml.cyaml import CParser

MAX_BYTES = 4 * 1024 * 1024     # a map of 100 tiles x 1260 units x 50 joints is ~ 3 MB
MAX_DEPTH = 16                  # the deepest file here (a map) nests 4 deep


def load_yaml_text(text, what, error=ValueError, max_bytes=MAX_BYTES, max_depth=MAX_DEPTH):
    """Return the content of a YAML text, or raise ``error`` saying what it is and why not."""
    if isinstance(text, bytes):
        try:
            text = text.decode('utf-8')
        except UnicodeDecodeError as err:
            raise error(f'{what} is not UTF-8 text: {err}') from None
    if len(text) > max_bytes:
        raise error(f'{what} is {len(text)} characters long, more than the {max_bytes} '
                    'allowed')
    if flow_depth(text) > max_depth:
        raise error(f'{what} nests deeper than {max_depth} levels')
    loader = (_LibyamlLimitedLoader if LIBYAML else _LimitedLoader)(text, max_depth)
    try:
        return loader.get_single_data()
    except _Refused as err:
        raise error(f'{what} {err}') from None
    except yaml.YAMLError as err:
        raise error(f'{what} is not valid YAML (truncated or damaged?): {err}') from None
    finally:
        loader.dispose()


class _Refused(yaml.YAMLError):
    """A YAML text that is valid but not accepted: too deep, or with aliases."""


class _Limits:
    """A composer's limits: aliases and nests deeper than max_depth refused as it goes."""

    depth = 0        # how deep the composer is now (each loader sets max_depth)

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            raise _Refused(f'uses YAML aliases (*{self.peek_event().anchor}), which are not '
                           'accepted here')
        self.depth += 1
        try:
            if self.depth > self.max_depth:
                raise _Refused(f'nests deeper than {self.max_depth} levels')
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


class _LimitedLoader(_Limits, yaml.SafeLoader):
    """PyYAML's safe loader, with the limits."""

    def __init__(self, text, max_depth):
        super().__init__(text)
        self.max_depth = max_depth


if LIBYAML:
    class _LibyamlLimitedLoader(_Limits, Composer, CParser, SafeConstructor, Resolver):
        """libyaml's parser, PyYAML's composer with the limits, and its safe constructor."""

        def __init__(self, text, max_depth):
            CParser.__init__(self, text)
            Composer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)
            self.max_depth = max_depth


def dump_yaml_text(data, **options):
    """Return the YAML text of plain data (``yaml.safe_dump``'s text and options)."""
    return yaml.dump(data, Dumper=yaml.CSafeDumper if LIBYAML else yaml.SafeDumper,
                     **options)


def flow_depth(text):
    """Return how deep the brackets and braces of a text nest, quoted strings left out."""
    # PyYAML's scanner is slow on deep flow nests before its first event comes: they are
    # found here first, in time linear in the text
    if text.count('[') + text.count('{') <= MAX_DEPTH:
        return 0
    codes = np.frombuffer(_QUOTED.sub('', text).encode('utf-8'), dtype=np.uint8)
    steps = np.zeros(codes.shape, dtype=np.int64)
    steps[(codes == ord('[')) | (codes == ord('{'))] = 1
    steps[(codes == ord(']')) | (codes == ord('}'))] = -1
    return int(np.cumsum(steps).max(initial=0))


_QUOTED = re.compile(r"'[^']*'|\"(?:[^\"\\]|\\.)*\"")


def read_yaml_file(path, what, error=ValueError, max_bytes=MAX_BYTES):
    """Return the content of a YAML file, or raise ``error`` saying what it is and why not."""
    data = read_bytes(path, what, error, max_bytes)    # a regular file only, bounded
    return load_yaml_text(data, f'{what} {path}', error, max_bytes)
