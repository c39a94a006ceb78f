"""Recording runs as rosbag2 bags (MCAP storage) and reading them back, without rclpy.

A bag here has the layout ``ros2 bag record`` writes on Jazzy: a directory with a
``metadata.yaml`` (rosbag2 format version 9) and one storage file — MCAP by default,
sqlite3 on request — holding CDR-serialized messages, the offered QoS profiles of each
topic, the RIHS01 type hash and the full message definition of every type, so that
``ros2 bag info`` / ``ros2 bag play`` on a ROS 2 install and third-party readers (rosbags,
``mcap``) read it without our packages (known differences: see the end of this text).
Writing and reading are delegated to the maintained ``rosbags`` library
(:class:`rosbags.rosbag2.Writer`, :class:`rosbags.highlevel.AnyReader`); this package adds
what it lacks for this project, one concern per module:

* :mod:`og_planner.bag.interfaces` — :class:`InterfaceLibrary` finds the ``.msg`` and
  ``.action`` files of any package on the ament index (``AMENT_PREFIX_PATH``; the source
  tree as a fallback for ``og_interfaces_msgs``), derives the implicit types of actions
  (``Execute_Goal``, ``Execute_Result``, ``Execute_Feedback``, ``Execute_FeedbackMessage``)
  and builds each type's full definition the way rosbag2 does — the original text with its
  comments, then every dependency after a ``MSG:`` separator line.
  :func:`project_typestore` is the Jazzy typestore with our types registered.
* :mod:`og_planner.bag.qos` — :func:`qos_profile`, offered QoS profiles as rosbag2
  stores them.
* :mod:`og_planner.bag.writer` — :class:`BagWriter` wraps the rosbags writer: one
  connection per topic, offered QoS profiles, one lock around every write, and a clean
  close (``metadata.yaml`` written) even when the ``with`` block is left by an exception
  or a signal. Against what cannot be caught (SIGKILL, a crash, a power cut) it closes the
  pending MCAP chunk and fsyncs the file every ``flush_interval``
  (:data:`DEFAULT_FLUSH_INTERVAL`, 0.25 s), so that the storage file always holds complete
  chunks up to the last flush.
* :mod:`og_planner.bag.reader` — :class:`BagReader`, :func:`read_messages`,
  :func:`messages_by_topic` and :func:`bag_info` yield deserialized messages per topic
  (the objects of rosbags' typestore, built from the definitions embedded in the bag) and
  turn a missing, empty, unfinished, truncated or foreign bag into a :class:`BagError`
  (:mod:`og_planner.bag.errors`) saying which.
* :mod:`og_planner.bag.recovery` (``og-bag-repair``; ``og-report`` into a copy) rebuilds a
  finished bag from the complete chunks of a killed recording. It is not imported here
  (it needs ``mcap``): ``from og_planner.bag.recovery import recover_bag``.

No rclpy import here; ``og-report`` and the tests use this package directly, the recorder
node (:mod:`og_planner.recorder.node`) feeds it raw CDR bytes from rclpy subscriptions.

Known differences from a bag of ``ros2 bag record`` (Jazzy): ``ros_distro: rosbags``; the
storage file is ``<bag>.mcap`` (not ``<bag>_0.mcap``), unsplit, with uncompressed chunks
(one per flush interval at most, instead of rosbag2's fixed-size chunks);
MCAP channels carry ``offered_qos_profiles`` but no ``topic_type_hash`` entry; a message's
``publish_time`` equals its ``log_time`` (the receive time); ``metadata.yaml`` keys are
sorted. Action types (``*_FeedbackMessage``) get a full definition that rosbags decodes
(rosbag2 on Jazzy leaves it empty; ``mcap-ros2-support`` 0.6 cannot parse its
``pkg/action/Name`` field types).
"""
