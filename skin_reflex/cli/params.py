"""``python -m skin_reflex params [--markdown]``: the parameter file, or the parameters' doc."""

import sys


def add_parser(commands):
    """Add the params verb."""
    p = commands.add_parser('params', help="every node's parameters with their defaults, as "
                            'config/skin_reflex.yaml holds them')
    p.add_argument('--markdown', action='store_true',
                   help='doc/parameters.md instead: the same as tables')
    p.set_defaults(verb=run)


def run(args):
    """Print the text; return the exit code."""
    from skin_reflex.ros.parameters.documents import markdown_text, parameter_file_text
    sys.stdout.write(markdown_text() if args.markdown else parameter_file_text())
    return 0
