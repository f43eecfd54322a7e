"""Bags record each topic's offered QoS as rosbag2 Jazzy does, and replay offers it again
(issue 29.4): the recorder's bag read back with mcap and with rosbags, the replay's publishers
seen in the ROS graph, an older bag without QoS replayed with the system's contract."""

import signal
import time

import pytest
import yaml

from hums_mmae.tools import bagio
from hums_runtime import discovery, system_topics

pytestmark = pytest.mark.ros

LATCHED = system_topics.MMAE_CONFIG_TOPIC
STREAM = system_topics.TACHO_TOPIC
# rosbag2_storage's serialize_rclcpp_qos_vector (Jazzy, metadata version 9): the keys in this
# order, policies by name, durations as {sec, nsec}
JAZZY_KEYS = ["history", "depth", "reliability", "durability", "deadline", "lifespan",
              "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"]


def test_recorder_writes_offered_qos_as_rosbag2(ros, spawn, tmp_path):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from std_msgs.msg import String

    from hums_interfaces.msg import Tacho

    bag = tmp_path / "bag"
    rec = spawn("hums_mmae.tools.recorder", {"bag_path": str(bag), "topics": [LATCHED, STREAM],
                                             "flush_period_s": 0.1}).wait_ready(30)
    cfg = ros.node.create_publisher(String, LATCHED, system_topics.topic_qos(LATCHED))
    tacho = ros.node.create_publisher(Tacho, STREAM, system_topics.topic_qos(STREAM))
    assert discovery.wait_for_matched(ros.node, ros.executor, [(cfg, 1), (tacho, 1)], 10)
    cfg.publish(String(data="{}"))
    for i in range(5):
        tacho.publish(Tacho(sample_index=i))
    ros.spin_for(0.5)
    assert rec.stop(signal.SIGINT) == 0, rec.output()

    # mcap: the channel metadata key, a YAML string in Jazzy's key order
    with open(bagio.mcap_files(bag)[0], "rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    for topic, durability in ((LATCHED, "transient_local"), (STREAM, "volatile")):
        text = channels[topic].metadata["offered_qos_profiles"]
        assert not text.endswith("\n") and text.startswith("- history: keep_last\n")
        (entry,) = yaml.safe_load(text)
        assert list(entry) == JAZZY_KEYS
        contract = system_topics.topic_qos(topic)
        assert entry["depth"] == contract.depth
        assert (entry["reliability"], entry["durability"]) == ("reliable", durability)
        assert entry["deadline"] == {"sec": 0, "nsec": 0}
        assert list(entry["liveliness_lease_duration"]) == ["sec", "nsec"]
        assert text == bagio.qos_yaml([bagio.offered_qos(contract)])
    # metadata.yaml: the same profiles as a list, and the distribution
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy"
    by_topic = {t["topic_metadata"]["name"]: t["topic_metadata"]
                for t in meta["topics_with_message_count"]}
    assert by_topic[LATCHED]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert by_topic[STREAM]["offered_qos_profiles"][0]["durability"] == "volatile"
    # rosbags reads them back
    with AnyReader([bag]) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert qos[LATCHED][0].durability == QosDurability.TRANSIENT_LOCAL
    assert qos[LATCHED][0].reliability == QosReliability.RELIABLE
    assert qos[LATCHED][0].history == QosHistory.KEEP_LAST
    assert qos[STREAM][0].durability == QosDurability.VOLATILE
    assert bagio.recorded_qos(bag) == qos


def _qos_bag(path, with_qos: bool):
    """A bag of the truth's config (latched by contract) and the tacho (volatile by contract);
    with_qos: the tacho recorded as offered transient-local, depth 7 (not the contract)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    store = bagio.typestore()
    w = bagio.BagWriter(path)
    tacho_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=7,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
    w.add_topic(system_topics.TRUTH_CONFIG_TOPIC, "std_msgs/msg/String",
                [bagio.offered_qos(system_topics.topic_qos(system_topics.TRUTH_CONFIG_TOPIC))]
                if with_qos else ())
    w.add_topic(STREAM, "hums_interfaces/msg/Tacho",
                [bagio.offered_qos(tacho_qos)] if with_qos else ())
    t0 = time.time_ns()
    String = store.types["std_msgs/msg/String"]
    w.write(system_topics.TRUTH_CONFIG_TOPIC, t0,
            bagio.serialize(String(data="{}"), "std_msgs/msg/String"))
    from rclpy.serialization import serialize_message

    from hums_interfaces.msg import Tacho

    for i in range(20):
        w.write(STREAM, t0 + (i + 1) * 10_000_000, serialize_message(Tacho(sample_index=i)))
    w.close()


def _replay_publishers(ros, spawn, bag, tmp_path):
    """Start `hums replay`, read its publishers' offered QoS from the graph, let it run."""
    from std_msgs.msg import String

    from hums_interfaces.msg import Tacho

    rp = spawn("hums_mmae.tools.replay", extra_args=[str(bag), "--rate", "0",
                                                    "--discovery-timeout", "30"], name="replay")
    topics = (system_topics.TRUTH_CONFIG_TOPIC, STREAM)

    def offers():
        return {t: [i.qos_profile for i in ros.node.get_publishers_info_by_topic(t)]
                for t in topics}
    ros.spin_until(lambda: all(offers().values()), 30, "the replay's publishers")
    got = offers()
    # then let it replay: a subscriber on each topic
    subs = [ros.node.create_subscription(String, system_topics.TRUTH_CONFIG_TOPIC, lambda m: 0,
                                         system_topics.topic_qos(system_topics.TRUTH_CONFIG_TOPIC)),
            ros.node.create_subscription(Tacho, STREAM, lambda m: 0,
                                         system_topics.topic_qos(STREAM))]
    ros.spin_until(lambda: rp.proc.poll() is not None, 30, "the replay's end")
    for s in subs:
        ros.node.destroy_subscription(s)
    assert rp.proc.returncode == 0, rp.output()
    return got, rp.output()


def test_replay_offers_the_recorded_qos(ros, spawn, tmp_path):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    bag = tmp_path / "bag"
    _qos_bag(bag, with_qos=True)
    got, out = _replay_publishers(ros, spawn, bag, tmp_path)
    (tacho,) = got[STREAM]
    assert tacho.durability == DurabilityPolicy.TRANSIENT_LOCAL  # recorded, not the contract
    assert tacho.reliability == ReliabilityPolicy.RELIABLE
    (cfg,) = got[system_topics.TRUTH_CONFIG_TOPIC]
    assert cfg.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert "topic contract" not in out, out


def test_replay_of_a_bag_without_qos_uses_the_contract_and_says_so_once(ros, spawn, tmp_path):
    from rclpy.qos import DurabilityPolicy

    bag = tmp_path / "old_bag"
    _qos_bag(bag, with_qos=False)
    assert bagio.recorded_qos(bag) == {system_topics.TRUTH_CONFIG_TOPIC: [], STREAM: []}
    got, out = _replay_publishers(ros, spawn, bag, tmp_path)
    assert got[STREAM][0].durability == DurabilityPolicy.VOLATILE  # the contract
    assert got[system_topics.TRUTH_CONFIG_TOPIC][0].durability == \
        DurabilityPolicy.TRANSIENT_LOCAL  # latched by contract
    assert out.count("topic contract") == 1, out
    assert "2 of 2 topics" in out, out


def test_replay_qos_rules():
    """The recorded profile as rosbag2 play adapts it: a profile recorded from DDS discovery
    (history unknown, depth 0) keeps the contract's history; mixed offers fall back."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.interfaces import QosDurability, QosHistory

    from hums_mmae.tools.replay import replay_qos

    contract = system_topics.topic_qos(STREAM)
    discovered = bagio.offered_qos(QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                              reliability=ReliabilityPolicy.BEST_EFFORT))
    discovered = discovered._replace(history=QosHistory.UNKNOWN, depth=0)
    q, how = replay_qos([discovered], contract)
    assert how == "recorded"
    assert (q.history, q.depth) == (HistoryPolicy.KEEP_LAST, contract.depth)
    assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert q.reliability == ReliabilityPolicy.BEST_EFFORT
    other = discovered._replace(durability=QosDurability.VOLATILE)
    q, how = replay_qos([discovered, other], contract)
    assert q is contract and how.startswith("contract:")
    assert replay_qos([], contract) == (contract, "contract")


def test_a_cut_off_bag_keeps_its_qos_and_recover_writes_it(tmp_path):
    """The QoS of a bag cut off by a crash (no metadata.yaml, no summary) is read from its MCAP
    channel records, and `hums bag recover` writes it into the complete copy."""
    bag = tmp_path / "bag"
    _qos_bag(bag, with_qos=True)
    want = bagio.recorded_qos(bag)
    assert want[STREAM][0].depth == 7
    cut = tmp_path / "cut"
    cut.mkdir()
    data = bagio.mcap_files(bag)[0].read_bytes()
    (cut / "cut.mcap").write_bytes(data[:len(data) * 2 // 3])  # no summary, no footer
    assert not bagio.bag_info(cut).complete
    assert bagio.recorded_qos(cut) == want
    out = bagio.recover_bag(cut, tmp_path / "recovered")
    assert bagio.bag_info(out).complete and bagio.recorded_qos(out) == want
