"""Tests of og_planner.bag: rosbag2 bags written with rosbags and read back.

No ROS graph: messages are built with the generated Python classes and serialized with
``wire_bytes`` (what a raw subscription delivers), written with
:class:`~og_planner.bag.writer.BagWriter` and read back with the AnyReader-based helpers, which
know nothing of our types beyond the definitions embedded in the bag.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.msg')
pytest.importorskip('rclpy.serialization')

from action_msgs.msg import GoalInfo, GoalStatus, GoalStatusArray
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, PoseWithCovarianceStamped
from std_msgs.msg import String
from nav_msgs.msg import Path as PathMsg
from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import (BeliefComponent, BeliefState, BeliefTrajectory,
                                    ControlCommand, ExecutionEvent, Landmark, PlanningProblem,
                                    RangeMeasurement, RobotInfo)
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML
from visualization_msgs.msg import Marker, MarkerArray

from og_planner.bag.interfaces import PROJECT_TOPICS, InterfaceLibrary, project_typestore
from og_planner.bag.errors import BagError
from og_planner.bag.reader import BagReader, bag_info, messages_by_topic, read_messages, to_builtin
from og_planner.bag.writer import BagWriter
from og_planner.bag.qos import qos_profile
from wire import wire_bytes

LATCHED = qos_profile('reliable', 'transient_local')
SENSOR = qos_profile('best_effort', 'volatile')
RELIABLE = qos_profile('reliable', 'volatile')


def _header(msg, i: int, frame: str = 'map'):
    msg.header.stamp.sec = 1_700_000_000 + i
    msg.header.stamp.nanosec = 1000 * i + 7
    msg.header.frame_id = frame
    return msg


def _belief(i: int) -> BeliefState:
    """Return a belief: a mixture of ``i % 3`` components (issue 22; 0: one Gaussian)."""
    c = i % 3
    return _header(BeliefState(step=i, mean=[0.5 * i, -1.25 * i],
                               covariance=[1.0 + i, 0.1, 0.1, 2.0 + i], ambiguous=c == 2,
                               components=[BeliefComponent(
                                   weight=1.0 / c, mean=[0.5 * i, float(k)],
                                   covariance=[1.0 + k, 0.1, 0.1, 2.0]) for k in range(c)]), i)


def _problem(i: int) -> PlanningProblem:
    return PlanningProblem(
        start_mean=[0.0, float(i)], initial_covariance=[1.0, 0.0, 0.0, 1.0], goal=[5.0, 5.0],
        goal_radius=0.25, horizon=3 + i, control_bound=1.5, control_weight=[0.1, 0.0, 0.0, 0.1],
        process_noise=[0.01, 0.0, 0.0, 0.01], measurement_noise=0.04,
        distance_noise_coeff=0.001 * i, motion_model='single_integrator',
        observation_model='range_squared',
        landmarks=[Landmark(id=k, position=Point(x=float(k), y=2.0 * k, z=0.0))
                   for k in range(3)])


def _trajectory(i: int) -> BeliefTrajectory:
    return _header(BeliefTrajectory(problem=_problem(i), objective='og', og_measure='det_inv',
                                    state_dim=2, control_dim=2,
                                    beliefs=[_belief(t) for t in range(4)],
                                    controls=[0.25 * i, -0.5] * 3, filter='ekf',
                                    plan_id=f'plan-{i}', revision=i, start_step=i), i)


def _feedback_message(i: int):
    msg = Execute.Impl.FeedbackMessage()
    msg.goal_id.uuid = [(i + k) % 256 for k in range(16)]
    msg.feedback = Execute.Feedback(step=i, estimate=_belief(i), planned_trace=0.5 + i,
                                    executed_trace=0.75 + i)
    return msg


def _messages(i: int) -> dict:
    """One message of every project type (and of every type of ours) per index ``i``."""
    pose = _header(PoseStamped(), i)
    pose.pose.position.x, pose.pose.orientation.w = 0.1 * i, 1.0
    estimate = _header(PoseWithCovarianceStamped(), i)
    estimate.pose.pose.position.y = -0.2 * i
    estimate.pose.covariance = [float(k + i) for k in range(36)]
    path = _header(PathMsg(), i)
    path.poses = [_header(PoseStamped(), k) for k in range(3)]
    marker = _header(Marker(ns='plan', id=i, type=Marker.LINE_STRIP), i)
    marker.points = [Point(x=1.0, y=2.0), Point(x=3.0, y=float(i))]
    status = GoalStatusArray(status_list=[GoalStatus(
        goal_info=GoalInfo(), status=GoalStatus.STATUS_EXECUTING)])
    status.status_list[0].goal_info.goal_id.uuid = [i] * 16
    diagnostics = _header(DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='tracker', message=f'step {i}',
        values=[KeyValue(key='nees', value=str(1.5 * i))])]), i)
    return {
        '/planned_trajectory': _trajectory(i),
        '/planned_path': path,
        '/plan_markers': MarkerArray(markers=[marker]),
        '/cmd': _header(ControlCommand(step=i, values=[0.3, -0.1 * i]), i),
        '/range': _header(RangeMeasurement(step=i, model='range', landmark_ids=[0, 2],
                                           values=[1.5, 2.5 + i], variances=[0.04, 0.05]),
                          i, 'base_link'),
        '/ground_truth': pose,
        '/ground_truth_state': _header(BeliefState(step=i, mean=[0.1 * i, 0.2 * i],
                                                   covariance=[0.0] * 4), i),
        '/estimate': estimate,
        '/executed_belief': _belief(i),
        '/execute/_action/feedback': _feedback_message(i),
        '/execute/_action/status': status,
        # A project topic (the recorder's default list): the tracker's execution events.
        '/execution_events': _header(ExecutionEvent(
            execution_id=f'{i:032x}', plan_id=f'plan-{i}', revision=i, step=2 * i,
            event=('started', 'replanned', 'succeeded')[i % 3], message=f'event {i}'), i),
        '/diagnostics': diagnostics,
        '/robot_info': _header(RobotInfo(
            ready=True, revision=i, mode='lockstep', motion_model='single_integrator',
            state_dim=2, control_dim=2, observation_model='range',
            landmarks=[Landmark(id=i, position=Point(x=1.0, y=float(i)))],
            workspace_bound=1e3, control_bound=0.8, measurement_noise=0.1,
            distance_noise_coeff=0.0, process_noise=[0.3, 0.0, 0.0, 0.1],
            start_mean=[-1.5, -0.5], initial_covariance=[0.025, 0.0, 0.0, 0.025]), i),
        '/run_info': String(data='{"format": "og_planner/run_info", "step": %d}' % i),
        '/test/landmark': Landmark(id=i, position=Point(x=1.0, y=float(i))),
        '/test/problem': _problem(i),
        '/test/goal': Execute.Goal(plan=_trajectory(i)),
        '/test/result': Execute.Result(success=bool(i % 2), message=f'done {i}',
                                       executed_beliefs=[_belief(i)],
                                       planned_traces=[1.0, 0.5], executed_traces=[1.1]),
        '/test/feedback': _feedback_message(i).feedback,
    }


TYPES = {
    **{f'/{k}' if not k.startswith('/') else k: v for k, v in PROJECT_TOPICS.items()},
    '/test/landmark': 'og_interfaces_msgs/msg/Landmark',
    '/test/problem': 'og_interfaces_msgs/msg/PlanningProblem',
    '/test/goal': 'og_interfaces_msgs/action/Execute_Goal',
    '/test/result': 'og_interfaces_msgs/action/Execute_Result',
    '/test/feedback': 'og_interfaces_msgs/action/Execute_Feedback',
}
QOS = {'/planned_trajectory': LATCHED, '/planned_path': LATCHED, '/plan_markers': LATCHED,
       '/range': SENSOR}
COUNT = 3


def _write_bag(path: Path, storage: str = 'mcap', count: int = COUNT) -> dict:
    """Write ``count`` messages per topic; return ``{topic: [(t_ns, msg), ...]}``."""
    sent: dict = {t: [] for t in TYPES}
    with BagWriter(path, storage) as writer:
        for topic, msgtype in TYPES.items():
            writer.add_topic(topic, msgtype, [QOS.get(topic, RELIABLE)])
        stamp = 1_700_000_000_000_000_000
        for i in range(count):
            for topic, msg in _messages(i).items():
                stamp += 1000
                writer.write(topic, stamp, wire_bytes(msg))
                sent[topic].append((stamp, msg))
    return sent


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    """Write a bag with every project message type; return it and what was written into it."""
    path = tmp_path_factory.mktemp('bags') / 'run'
    return path, _write_bag(path)


def test_project_type_hashes_match_rosidl():
    library = InterfaceLibrary()
    store = project_typestore(library)
    share = library.share_dir('og_interfaces_msgs')
    reference = {}
    for path in share.glob('*/*.json'):  # rosidl's type descriptions, next to the .msg
        reference.update({h['type_name']: h['hash_string']
                          for h in json.loads(path.read_text())['type_hashes']})
    if not reference:
        pytest.skip('no installed type descriptions (*.json) to compare with')
    names = library.interfaces('og_interfaces_msgs')
    assert 'og_interfaces_msgs/action/Execute_FeedbackMessage' in names
    for name in names:
        assert store.hash_rihs01(name) == reference[name], name


def test_interface_files_found_in_the_source_tree_without_ament_prefix():
    # The fallback when og_interfaces_msgs is on no prefix: <repo>/og_interfaces_msgs, found
    # from the module's own location (which depends on its depth in the package).
    repo = Path(__file__).resolve().parents[2]
    library = InterfaceLibrary(prefixes=[])
    assert library.share_dir('og_interfaces_msgs') == repo / 'og_interfaces_msgs'
    assert 'og_interfaces_msgs/msg/BeliefState' in library.interfaces('og_interfaces_msgs')


def test_definition_is_rosbag2_full_text():
    text = InterfaceLibrary().definition('og_interfaces_msgs/action/Execute_FeedbackMessage')
    blocks = text.split('=' * 80 + '\n')
    assert blocks[0] == ('unique_identifier_msgs/UUID goal_id\n'
                         'og_interfaces_msgs/action/Execute_Feedback feedback\n\n')
    headers = [b.splitlines()[0] for b in blocks[1:]]
    # Depth first, dependencies in sorted order, each once (rosbag2's order).
    assert headers == ['MSG: og_interfaces_msgs/action/Execute_Feedback',
                       'MSG: og_interfaces_msgs/BeliefState',
                       'MSG: og_interfaces_msgs/BeliefComponent', 'MSG: std_msgs/Header',
                       'MSG: builtin_interfaces/Time', 'MSG: unique_identifier_msgs/UUID']
    # Relative names inside the action are qualified; comments are kept.
    assert 'og_interfaces_msgs/BeliefState estimate' in blocks[1]
    assert '# EKF estimate after the update at step t.' in blocks[1]


def test_round_trip_every_project_type(written):
    path, sent = written
    received = messages_by_topic(path)
    assert set(received) == set(TYPES)
    for topic, messages in received.items():
        assert len(messages) == len(sent[topic]) == COUNT, topic
        for got, (stamp, msg) in zip(messages, sent[topic]):
            assert got.msgtype == TYPES[topic]
            assert got.timestamp == stamp
            assert to_builtin(got.message) == to_builtin(msg), topic
    # Time order across topics, and topic filtering.
    stamps = [m.timestamp for m in read_messages(path)]
    assert stamps == sorted(stamps) and len(stamps) == COUNT * len(TYPES)
    ranges = list(read_messages(path, topics=['/range']))
    assert [m.message.step for m in ranges] == list(range(COUNT))
    assert list(read_messages(path, topics=['/nothing'])) == []


def test_metadata_yaml(written):
    path, _ = written
    meta = YAML(typ='safe').load((path / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run.mcap'] and (path / 'run.mcap').is_file()
    assert info['message_count'] == COUNT * len(TYPES)
    assert info['compression_mode'] == '' and info['compression_format'] == ''
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(TYPES)
    store = project_typestore()
    for name, entry in topics.items():
        meta_topic = entry['topic_metadata']
        assert entry['message_count'] == COUNT
        assert meta_topic['type'] == TYPES[name]
        assert meta_topic['serialization_format'] == 'cdr'
        assert meta_topic['type_description_hash'] == store.hash_rihs01(TYPES[name])
        (qos,) = meta_topic['offered_qos_profiles']
        expected = QOS.get(name, RELIABLE)
        assert qos['reliability'] == expected.reliability.name.lower()
        assert qos['durability'] == expected.durability.name.lower()
        assert qos['history'] == 'unknown' and qos['depth'] == 0
        assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
        assert qos['liveliness'] == 'automatic'
    summary = bag_info(path)
    assert summary.storage_identifier == 'mcap' and summary.message_count == COUNT * len(TYPES)
    assert summary.topics['/range'].offered_qos[0].reliability.name == 'BEST_EFFORT'
    assert summary.topics['/planned_trajectory'].offered_qos[0].durability.name == \
        'TRANSIENT_LOCAL'


def test_definitions_are_embedded(written):
    path, _ = written
    with Reader(path) as reader:  # the raw connections, as a foreign reader sees them
        defs = {c.topic: c.msgdef.data for c in reader.connections}
    assert '# Planning horizon K >= 1' in defs['/planned_trajectory']  # original text
    assert 'MSG: og_interfaces_msgs/PlanningProblem' in defs['/planned_trajectory']
    assert 'MSG: og_interfaces_msgs/action/Execute_Feedback' in defs['/execute/_action/feedback']
    # AnyReader with no registration (an empty typestore) decodes our types.
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == '/execute/_action/feedback']
        decoded = [reader.deserialize(raw, c.msgtype)
                   for c, _, raw in reader.messages(connections=conns)]
    assert [m.feedback.step for m in decoded] == list(range(COUNT))
    assert decoded[2].goal_id.uuid.tolist() == [(2 + k) % 256 for k in range(16)]


def test_third_party_mcap_reader(written):
    pytest.importorskip('mcap_ros2.decoder')
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path, sent = written
    # mcap-ros2-support's .msg parser (rosidl_adapter's) only knows pkg/Name field types, so
    # it cannot decode the action types, which reference pkg/action/Name types.
    plain = [t for t, k in TYPES.items() if '/action/' not in k]
    with open(path / 'run.mcap', 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        got = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=plain):
            got.setdefault(channel.topic, []).append((message.log_time, decoded))
        summary = reader.get_summary()
    assert {t: len(v) for t, v in got.items()} == {t: COUNT for t in plain}
    trajectory = got['/planned_trajectory'][1][1]
    assert trajectory.problem.landmarks[2].position.y == 4.0
    assert list(trajectory.controls) == [0.25, -0.5] * 3
    assert got['/range'][0][0] == sent['/range'][0][0]
    assert got['/plan_markers'][2][1].markers[0].points[1].y == 2.0
    schemas = {s.name: s for s in summary.schemas.values()}
    feedback = schemas['og_interfaces_msgs/action/Execute_FeedbackMessage']
    assert feedback.encoding == 'ros2msg' and b'goal_id' in feedback.data
    channels = {c.topic: c for c in summary.channels.values()}
    assert 'reliability: best_effort' in channels['/range'].metadata['offered_qos_profiles']


def test_sqlite3_round_trip(tmp_path):
    path = tmp_path / 'run_sqlite'
    sent = _write_bag(path, storage='sqlite3', count=2)
    meta = YAML(typ='safe').load((path / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['storage_identifier'] == 'sqlite3'
    received = messages_by_topic(path)
    assert {t: len(v) for t, v in received.items()} == {t: 2 for t in TYPES}
    assert to_builtin(received['/planned_trajectory'][1].message) == \
        to_builtin(sent['/planned_trajectory'][1][1])
    database = path / 'run_sqlite.db3'
    data = database.read_bytes()
    database.write_bytes(data[:len(data) // 2])
    err = _error(path)
    assert err.kind == 'truncated' and 'run_sqlite.db3' in str(err)


# -- bad input ---------------------------------------------------------------------------

def _error(path) -> BagError:
    with pytest.raises(BagError) as info:
        list(read_messages(path))
    assert isinstance(info.value, ValueError)
    return info.value


def test_missing_bag(tmp_path):
    err = _error(tmp_path / 'nope')
    assert err.kind == 'missing' and 'does not exist' in str(err)


def test_empty_directory(tmp_path):
    err = _error(tmp_path)
    assert err.kind == 'empty' and 'empty' in str(err)


def test_truncated_mcap(written, tmp_path):
    source, _ = written
    cut = tmp_path / 'cut'
    shutil.copytree(source, cut)
    data = (cut / 'run.mcap').read_bytes()
    (cut / 'run.mcap').write_bytes(data[:len(data) // 2])
    err = _error(cut)
    assert err.kind == 'truncated' and 'truncated' in str(err) and 'run.mcap' in str(err)
    (cut / 'run.mcap').write_bytes(b'')
    assert _error(cut).kind == 'truncated'
    (cut / 'run.mcap').unlink()
    err = _error(cut)
    assert err.kind == 'truncated' and 'missing' in str(err)


def test_unfinished_bag_without_metadata(written, tmp_path):
    source, _ = written
    bag = tmp_path / 'killed'
    bag.mkdir()
    shutil.copy(source / 'run.mcap', bag / 'killed.mcap')
    err = _error(bag)
    assert err.kind == 'unfinished' and 'metadata.yaml' in str(err)


def test_foreign_directory_and_files(tmp_path):
    foreign = tmp_path / 'foreign'
    foreign.mkdir()
    (foreign / 'notes.bin').write_bytes(os.urandom(256))
    err = _error(foreign)
    assert err.kind == 'foreign' and 'not a rosbag2 bag' in str(err) and 'notes.bin' in str(err)
    (foreign / 'metadata.yaml').write_text('just: [some, yaml]\n')
    assert 'rosbag2_bagfile_information' in str(_error(foreign))
    (foreign / 'metadata.yaml').write_bytes(b'\x00{[: not yaml')
    assert _error(foreign).kind == 'foreign'
    assert _error(foreign / 'notes.bin').kind == 'foreign'
    fake = tmp_path / 'fake.mcap'
    fake.write_bytes(os.urandom(100))
    assert _error(fake).kind == 'foreign'


def test_writer_refuses_existing_path(tmp_path):
    existing = tmp_path / 'bag'
    existing.mkdir()
    (existing / 'keep.txt').write_text('precious')
    with pytest.raises(BagError) as info:
        BagWriter(existing)
    assert info.value.kind == 'exists' and 'refusing to overwrite' in str(info.value)
    assert sorted(p.name for p in existing.iterdir()) == ['keep.txt']
    assert (existing / 'keep.txt').read_text() == 'precious'
    with pytest.raises(BagError):
        BagWriter(tmp_path / 'new', storage='rosbag1')
    assert not (tmp_path / 'new').exists()


def test_bad_calls_leave_a_readable_bag(tmp_path):
    path = tmp_path / 'bag'
    cmd = wire_bytes(ControlCommand(step=4, values=[1.0, 2.0]))
    with BagWriter(path) as writer:
        writer.add_topic('/cmd', 'og_interfaces_msgs/msg/ControlCommand', [RELIABLE])
        with pytest.raises(BagError) as info:
            writer.add_topic('/other', 'og_interfaces_msgs/msg/NoSuchType')
        assert info.value.kind == 'type'
        for bad in [lambda: writer.add_topic('relative', 'std_msgs/msg/String'),
                    lambda: writer.add_topic('/cmd', 'std_msgs/msg/String'),
                    lambda: writer.add_topic('/x', 'not a type'),
                    lambda: writer.write('/unknown', 1, cmd),
                    lambda: writer.write('/cmd', -1, cmd),
                    lambda: writer.write('/cmd', 1.5, cmd),
                    lambda: writer.write('/cmd', 1, 'text')]:
            with pytest.raises(BagError):
                bad()
        writer.add_topic('/cmd', 'og_interfaces_msgs/msg/ControlCommand')  # same: no-op
        writer.write('/cmd', 5, cmd)
    with pytest.raises(BagError):
        writer.write('/cmd', 6, cmd)
    (only,) = list(read_messages(path))
    assert only.topic == '/cmd' and only.timestamp == 5 and only.message.step == 4
    assert bag_info(path).topics.keys() == {'/cmd'}


def test_interrupted_writer_closes_cleanly(tmp_path):
    path = tmp_path / 'interrupted'
    with pytest.raises(KeyboardInterrupt):
        with BagWriter(path) as writer:
            writer.add_topic('/cmd', 'og_interfaces_msgs/msg/ControlCommand')
            for step in range(5):
                writer.write('/cmd', 100 + step, wire_bytes(
                    ControlCommand(step=step)))
            raise KeyboardInterrupt
    assert (path / 'metadata.yaml').is_file()
    assert [m.message.step for m in read_messages(path)] == list(range(5))


def test_standard_type_from_ament_index(tmp_path):
    """A type outside the project store set-up is found on the ament index on demand."""
    from sensor_msgs.msg import Range
    store = project_typestore()
    path = tmp_path / 'bag'
    with BagWriter(path, typestore=store) as writer:
        writer.add_topic('/sonar', 'sensor_msgs/msg/Range')
        writer.write('/sonar', 1, wire_bytes(Range(range=2.5)))
    with BagReader(path) as reader:
        (msg,) = list(reader.messages())
    assert msg.message.range == 2.5
