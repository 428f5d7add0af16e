"""
How the kernel schedules a node process: ``nice`` and ``realtime_priority``, both opt-in.

The 1 kHz path (kuka_sim's loop, the bridge's datagrams, the mixer's reactions, the
explorer's commands) holds on a busy machine only if the kernel runs it before other
work. Beside a process spinning one core, on the normal scheduler, the sim ran at
0.81-0.76 of real time while it explored, reacted or recorded, and fewer of the touched
frames got their command (issue #9). Once the nodes exist (their threads and DDS's are
there then; threads started later inherit it), every thread of the process gets:

- ``nice`` (-20 to 19, 0 the default): the fair scheduler's weight. At -10 a thread of
  the system weighs nine times a normal one, so the 1 kHz path runs first when it wants
  to, and other work (RViz, a browser) still gets a share of the machine. Negative
  values need CAP_SYS_NICE or an RLIMIT_NICE (``@realtime - nice -20`` in
  /etc/security/limits.conf, the user in group realtime); without, one warning and 0.
- ``realtime_priority`` (1 to 99, 0: off, the default): SCHED_FIFO at that priority, as
  ros2_control's controller_manager runs its update loop (``thread_priority``). It wins
  over any normal work, and that is its danger: when real-time demand exceeds the
  machine (two whole systems on two cores), every normal process (a terminal's ``ros2
  service call``, RViz) gets the 5 % Linux's real-time throttling leaves. For a
  dedicated robot PC; needs an rtprio limit (``@realtime - rtprio 99``).

Both are off by default: raised, they decide who waits when the machine is overloaded,
and that is the user's call (README, "Scheduling", has the figures of each).

Every loop of these processes blocks on a socket, a wait set or an event between its
messages, so neither keeps a core to itself while it has nothing to do.
"""

import os

NICE = 'nice'                       # every node's parameters (ros.parameters.schema)
PRIORITY = 'realtime_priority'
DEFAULT_NICE = 0
DEFAULT_PRIORITY = 0


def apply(nice, priority, logger):
    """Give every thread of this process the nice value and, if > 0, SCHED_FIFO priority."""
    threads = sorted(int(tid) for tid in os.listdir('/proc/self/task'))
    said = []
    if nice:
        try:
            for tid in threads:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            said.append(f'nice {nice}')
        except OSError as err:
            _each(threads, lambda tid: os.setpriority(os.PRIO_PROCESS, tid, 0))
            logger.warn(f'nice {nice}: not allowed here ({err}): nice 0, so the 1 kHz path '
                        'may stutter on a busy machine (README, "Scheduling")')
    if priority > 0:
        try:
            for tid in threads:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            said.append(f'SCHED_FIFO priority {priority}')
        except (OSError, AttributeError) as err:
            # all or none: a half real-time process would wait on its own normal threads
            _each(threads, lambda tid: os.sched_setscheduler(tid, os.SCHED_OTHER,
                                                             os.sched_param(0)))
            logger.warn(f'realtime_priority {priority}: SCHED_FIFO not allowed here ({err}): '
                        'the normal scheduler (README, "Scheduling")')
    if said:
        logger.info(f'{" and ".join(said)} for the {len(threads)} threads of the process')


def add_arguments(parser, whose="every node's"):
    """Add ``--nice`` and ``--realtime-priority`` (the nodes' two) to a bench's parser."""
    parser.add_argument('--nice', type=int, default=DEFAULT_NICE, help=f'{whose} nice')
    parser.add_argument('--realtime-priority', type=int, default=DEFAULT_PRIORITY,
                        help=f'{whose} realtime_priority (0: none)')


def _each(threads, undo):
    for tid in threads:
        try:
            undo(tid)
        except (OSError, AttributeError):
            pass


def process_scheduling(nodes):
    """Return (nice, priority) the nodes of a process ask for: the strongest of each."""
    def values(name):
        return [n.get_parameter(name).value for n in nodes if n.has_parameter(name)]
    return (min(values(NICE), default=DEFAULT_NICE),
            max(values(PRIORITY), default=DEFAULT_PRIORITY))
