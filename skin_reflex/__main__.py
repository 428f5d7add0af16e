"""
``python -m skin_reflex``: the system on the simulated arm, maps and bags, from the shell.

``demo``, ``explore``, ``record``, ``replay``, ``bag-info``, ``map compare``, ``map
rebuild``, ``map rename-joints``, ``params``: one module of ``skin_reflex.cli`` per verb
group; ``--help`` of each says more.
"""

import argparse

from skin_reflex.cli import bag, demo, explore, map as map_verbs, params


def main(argv=None):
    """Run the verb of the command line; return its exit code."""
    parser = argparse.ArgumentParser(prog='python -m skin_reflex', description=__doc__.strip()
                                     .split('\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    for verbs in (demo, explore, bag, map_verbs, params):
        verbs.add_parser(commands)
    args = parser.parse_args(argv)
    return args.verb(args)


if __name__ == '__main__':
    raise SystemExit(main())
