"""``python -m skin_reflex demo [--out demo_report]``: the demo and its report."""


def add_parser(commands):
    """Add the demo verb."""
    d = commands.add_parser('demo', help='the whole system on the simulated arm, with a report')
    d.add_argument('--out', default='demo_report')
    d.set_defaults(verb=run)


def run(args):
    """Run the demo; return the exit code."""
    from skin_reflex.demo.run_demo import run as run_demo
    return run_demo(args.out)
