"""``python -m skin_reflex demo | explore``: not built yet; says so instead of pretending."""

import sys


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    command = argv[0] if argv else ''
    print(f'skin_reflex {command}: not implemented yet (see the README, "Status"). The nodes '
          'run with python -m skin_reflex.nodes.<name>.', file=sys.stderr)
    return 2


if __name__ == '__main__':
    raise SystemExit(main())
