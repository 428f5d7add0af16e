"""
The exploration's port to the arm and the skin over DDS: what ``core.exploration`` asks.

For one session (an exploration, the key poses, a return to the pose) it subscribes the
1 kHz streams, polled (``skin_reflex.ros.polling``): every ``/skin/accel`` frame and every
``/joint_states`` message (deep queues: none is lost between two polls), and every
``/skin/proximity`` frame (touch detection). ``next_tick`` waits for the next joint
state and takes the frames that came meanwhile; while a record runs it keeps them, per
skin branch, and every joint state that came, not only the newest: the regression
differentiates the joint motion twice, and a hole of a few tens of milliseconds in it
(a starved explorer) while the joints move at up to 11 Hz spoils the accelerations
across the hole. A joint state that names a joint twice is ignored; a second publisher
of ``/joint_states`` aborts the session, naming both.
Commands go out on ``velocity_controller/commands``.
"""

import time

import numpy as np
from sensor_msgs.msg import JointState
from skin_reflex.core.exploration import ExplorationAborted
from skin_reflex.ros import messages
from skin_reflex.ros.polling import PolledReader
from skin_reflex.ros.sources import join_name, UNKNOWN_NODE
from skin_reflex.wire import mixer_status
from std_msgs.msg import Float64MultiArray, String

# the publishers of /joint_states are counted this often (wall time) while a session runs
JOINT_STATE_PUBLISHERS_S = 0.5
# a session begins once no skin branch's unit list has come for this long (wall time):
# the bridges' latched lists arrive as each is discovered, a moment apart
UNITS_SETTLE_S = 0.5
IDLE_S = 0.005          # a wait for frames still on their way looks this often


class ExplorationPort:
    """One session's streams of an explorer node; ``close`` it when the session ends."""

    def __init__(self, node, branches, units_lock, keep_alive, task_pub=None,
                 task_speed=float('inf')):
        """
        Subscribe the streams on a helper node of ``node``'s.

        ``branches``: the node's SkinBranches (its units, read under ``units_lock``);
        ``keep_alive()`` is called on every wait (the mixer's quiet lease); ``task_pub``:
        the reflex mixer's ``~/task_commands``, which the commands go to instead of the
        arm (a move the skin protects), or None; ``task_speed``: the fastest joint velocity
        the mixer passes as a task (its max_velocity_rad_s).
        """
        self.node, self.branches, self.units_lock = node, branches, units_lock
        self.keep_alive = keep_alive
        self.reader = PolledReader(node, 'streams')
        self.js = self.reader.subscribe(JointState, messages.JOINT_STATES, messages.RECORDING,
                                        raw=True)
        self.accel = self.reader.subscribe(messages.Float32MultiArray, messages.SKIN_ACCEL,
                                           messages.RECORDING, raw=True)
        self.prox = self.reader.subscribe(messages.Float32MultiArray, messages.SKIN_PROXIMITY,
                                          messages.RECORDING, raw=True)
        self.state_reader = messages.JointStateReader()
        self.counts = {}                 # accelerometer frames a branch sent this session
        self.recording = None
        self.highest = None              # the record's highest proximity of each unit
        self.last_js = None
        self.publishers_counted_s = -float('inf')
        self.command_pub = node.command_pub if task_pub is None else task_pub
        self.as_task = task_pub is not None
        self.task_speed = task_speed
        self.last_status = None
        self.mixer_status = None if task_pub is None else self.reader.subscribe(
            String, f'{node.mixer}/status', messages.LATCHED)

    def close(self):
        self.recording = None
        self.reader.close()

    # --- the skin ------------------------------------------------------------------------

    def su_ids(self):
        with self.units_lock:
            return list(self.branches.su_ids) if self.branches.su_ids else None

    def frame_count(self):
        """Return how many accelerometer frames the stalest skin branch sent this session."""
        return min((self.counts.get(name, 0) for name in self.branches.names()), default=0)

    def collect_frames(self):
        """Take the skin frames that arrived; keep them if a record is running."""
        accel_msgs, prox_msgs = self.accel.take_all(), self.prox.take_all()
        with self.units_lock:
            if not len(self.branches):
                return
            recording = self.recording
            for msg in accel_msgs:
                try:
                    branch, values = self.branches.read(msg, ('unit', 'axis'))
                except ValueError as err:
                    self.node.get_logger().warn(f'skin frame ignored: {err}',
                                                throttle_duration_sec=2.0)
                    continue
                self.counts[branch.name] = self.counts.get(branch.name, 0) + 1
                if recording is not None:
                    recording['accel'].setdefault(branch.name, []).append(values)
            if recording is None:
                return
            n = len(self.branches.su_ids)
            for msg in prox_msgs:
                try:
                    branch, prox = self.branches.read(msg, ('unit',))
                except ValueError:
                    continue
                if self.highest is None or len(self.highest) != n:
                    self.highest = np.full(n, np.nan)
                self.highest[branch.rows] = np.fmax(self.highest[branch.rows], prox)

    def max_proximity(self):
        """Return the record's highest proximity of each unit so far, or None."""
        return self.highest

    def wait_for_skin(self, timeout_s):
        """Wait (wall time) until the unit list is known and skin frames arrive."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.keep_alive()
            self.collect_frames()
            with self.units_lock:
                if self.branches.held and self.branches.take_held():
                    self.node.units_changed_s = time.monotonic()
            # and no branch's unit list came for a moment: the others' are in too
            if self.su_ids() and self.frame_count() and \
                    time.monotonic() - self.node.units_changed_s >= UNITS_SETTLE_S:
                return
            time.sleep(0.01)
        raise ExplorationAborted('no skin frames (/skin/units, /skin/accel): is the skin '
                                 'bridge running?')

    # --- records -------------------------------------------------------------------------

    def begin_record(self):
        """Begin a record: the frames and joint states from now on are kept."""
        self.collect_frames()   # older frames and joint states are not part of the record
        self.js.take_all()
        self.recording = {'accel': {}, 'js': []}
        self.highest = None

    def recorded_frames(self):
        """Return how many frames the running record holds of its stalest branch."""
        per_branch = self.recording['accel']
        return min((len(per_branch.get(name, ())) for name in self.branches.names()),
                   default=0)

    def end_record(self, frames):
        """End the record; return it with its first ``frames`` frames of every branch."""
        record, self.recording = self.recording, None
        if not frames:
            return record
        # frame k of every branch, side by side in the union's unit order
        per_branch = record['accel']
        record['accel'] = np.concatenate([np.stack(per_branch[name][:frames])
                                          for name in self.branches.names()], axis=1)
        return record

    def idle(self):
        """Wait a moment for frames on their way, keeping the mixer quiet."""
        self.keep_alive()
        time.sleep(IDLE_S)
        self.collect_frames()

    # --- the arm -------------------------------------------------------------------------

    def next_tick(self, timeout_s=2.0):
        """
        Wait for the next /joint_states; return (sim time, {name: position}).

        The skin frames that arrived meanwhile are collected on the way.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            self.keep_alive()
            self.collect_frames()
            self.check_joint_state_publishers()
            newest = self.take_joint_states()
            if newest is not None:
                break
            left = deadline - time.monotonic()
            if left <= 0.0:
                raise ExplorationAborted('no /joint_states: is the arm running?')
            self.js.wait(min(left, 0.1))
        self.last_js, positions = newest
        return self.last_js.stamp_s, positions

    def take_joint_states(self):
        """
        Take the joint states that came; return (the newest good one, its positions) or None.

        While a record runs, each good one is kept in it; otherwise only the newest is read.
        """
        raws = self.js.take_all()
        if self.recording is None:
            raws = raws[::-1]       # newest first: the first good one is the tick
        newest = None
        for raw in raws:
            try:
                state = self.state_reader.read(raw)
                positions = messages.positions_by_name(state)
            except ValueError as err:
                self.node.get_logger().warn(f'joint state ignored: {err}',
                                            throttle_duration_sec=2.0)
                continue
            newest = state, positions
            if self.recording is None:
                break
            self.recording['js'].append((state.stamp_s, list(state.name),
                                         state.position.tolist()))
        return newest

    def last_stamp_s(self):
        """Return the stamp of the last joint state taken (sim time)."""
        return self.last_js.stamp_s

    def check_joint_state_publishers(self):
        """Abort when /joint_states has more than one publisher (which one is the arm)."""
        now = time.monotonic()
        if now - self.publishers_counted_s < JOINT_STATE_PUBLISHERS_S:
            return
        self.publishers_counted_s = now
        topic = self.js.subscription.topic_name
        # by node, from one look at the graph: a count of endpoints can see one node's
        # publisher twice while the graph settles, and an endpoint whose node the graph
        # does not name yet is judged at the next look
        infos = self.node.get_publishers_info_by_topic(topic)
        names = sorted({join_name(info.node_namespace, info.node_name) for info in infos
                        if info.node_name != UNKNOWN_NODE})
        if len(names) <= 1:
            return
        raise ExplorationAborted(f'{topic} has {len(names)} publishers ({", ".join(names)}): '
                                 'the arm is moved by what one of them says, and the other '
                                 'may say something else; stop the other one')

    def command(self, velocities):
        # the node keeps it: a last command that moved the arm is stopped as it closes,
        # and once it closes no exploration commands the arm any more. A task's: the
        # mixer stops the arm once the task goes silent
        with self.node.command_lock:
            if self.node.closing:
                raise ExplorationAborted('the node is shutting down')
            values = [float(v) for v in velocities]
            if not self.as_task:
                self.node.last_command = values
            self.command_pub.publish(Float64MultiArray(data=values))

    def speed_limit(self):
        """Return the fastest joint velocity a command may ask (a task's: the mixer's)."""
        return self.task_speed

    def why_still(self):
        """Return why the arm may not move, as the reflex mixer's status says ('' if none)."""
        newest = None if self.mixer_status is None else self.mixer_status.newest()
        self.last_status = newest if newest is not None else self.last_status
        why = '' if self.last_status is None else mixer_status.why_still(self.last_status.data)
        return f' (the reflex mixer, whose task this move is: {why})' if why else ''

    def progress(self, text):
        self.node.progress(text)
