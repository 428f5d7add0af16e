"""
``record``, ``replay`` and ``bag-info``: rosbag2 bags of a running session, without ros2 bag.

On the graph of ``ROS_DOMAIN_ID``, as ``ros2 bag record``, ``play`` and ``info`` do (which
the PyPI install lacks): ``clients.bag_session`` records and plays, ``wire.bag`` reads and
writes the bags. A missing or damaged bag: one ``error:`` line and exit code 2.
``bag-info`` imports no node, no simulator and no matplotlib.
"""

import sys


def add_parser(commands):
    """Add the record, replay and bag-info verbs."""
    r = commands.add_parser('record', help='record topics of the running graph into a bag')
    r.add_argument('--out', required=True, help='bag directory to create')
    r.add_argument('--topics', nargs='+', help='default: the session topics')
    r.add_argument('--seconds', type=float, default=10.0)
    r.add_argument('--storage', choices=['mcap', 'sqlite3'], default='mcap')
    r.set_defaults(verb=record)
    p = commands.add_parser('replay', help="publish a bag's messages again")
    p.add_argument('bag')
    p.add_argument('--topics', nargs='+', help='default: every topic of the bag')
    p.add_argument('--rate', type=float, default=1.0)
    p.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                   help='before playing, wait until every played topic has N matched '
                   'subscribers (always: until every subscriber the graph shows is matched)')
    p.add_argument('--discovery-timeout', type=float, default=10.0, metavar='S',
                   help='wait for the subscribers at most this long, then play (default 10)')
    p.add_argument('--delay', type=float, default=0.0, metavar='S',
                   help='then wait this long more before the first message')
    p.set_defaults(verb=replay)
    i = commands.add_parser('bag-info', help="a bag's topics, and a check that all read back")
    i.add_argument('bag')
    i.set_defaults(verb=bag_info)


def on_graph(name, action):
    """Run action(client) with a client of the ROS_DOMAIN_ID graph; a BagError: exit 2."""
    from skin_reflex.clients.graph_client import GraphClient
    from skin_reflex.wire.bag import BagError
    client = GraphClient(name)
    try:
        return action(client)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    finally:
        client.close()


def record(args):
    """Record topics of the graph into a bag; return the exit code."""
    from skin_reflex.clients import bag_session

    def action(client):
        counts = bag_session.record(client, args.out, args.topics or bag_session.SESSION_TOPICS,
                                    args.seconds, args.storage, progress=print)
        for topic, n in sorted(counts.items()):
            print(f'  {topic}: {n} messages')
        print(f'bag written: {args.out}')
        return 0
    return on_graph('skin_reflex_recorder_cli', action)


def replay(args):
    """Play a bag's messages again; return the exit code."""
    from skin_reflex.clients import bag_session

    def action(client):
        count = bag_session.replay(client, args.bag, args.topics, args.rate, progress=print,
                                   wait_for_subscribers=args.wait_for_subscribers,
                                   discovery_s=args.discovery_timeout, delay_s=args.delay)
        print(f'played {count} messages')
        return 0
    return on_graph('skin_reflex_player_cli', action)


def bag_info(args):
    """Say what a bag holds, and read every message back; return the exit code."""
    from skin_reflex.wire.bag import BagError, BagReader
    try:
        with BagReader(args.bag) as bag:
            topics = bag.topics()
            print(f'{args.bag}: {sum(n for _, n in topics.values())} messages, '
                  f'{bag.duration_s():.3f} s')
            for topic, (msgtype, n) in sorted(topics.items()):
                print(f'  {topic}  {msgtype}  {n}')
            bag.check()
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print('every message read back: the storage matches metadata.yaml')
    return 0
