<?xml version="1.0" encoding="UTF-8"?>
<!-- Loopback-only Fast DDS 2.14 transport profile of the HUMS system (passed by the launcher and
     the tests as FASTRTPS_DEFAULT_PROFILES_FILE; Fast DDS 2.14 ignores FASTDDS_DEFAULT_PROFILES_FILE).
     UDPv4 restricted to 127.0.0.1 plus shared memory; no built-in transports, so no traffic can
     leave the machine even if ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST were lost. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>hums_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>hums_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="hums_loopback_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>hums_shm</transport_id>
        <transport_id>hums_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <!-- Discovery at start-up: the four nodes of a flight start at once, and a participant
           that missed the others' first announcements found them only at the next periodic one
           (Fast DDS default: every 3 s), so `hums fly` took 5.4-5.6 s to its first sample; with
           announcements every 0.5 s (and 20 initial ones 100 ms apart) 2.8-3.1 s
           (hums bench -startup, docs/ros.md). A few hundred bytes per participant on loopback. -->
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <!-- Reliable recovery in tens of ms instead of seconds: Fast DDS's default heartbeat period is
       3 s, so a sample dropped on a briefly full queue of a low-rate topic (the tacho) would
       arrive up to 3 s late. QoS policies themselves still come from the ROS code. -->
  <data_writer profile_name="hums_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      <nackResponseDelay><sec>0</sec><nanosec>2000000</nanosec></nackResponseDelay>
    </times>
  </data_writer>
  <data_reader profile_name="hums_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>2000000</nanosec></heartbeatResponseDelay>
    </times>
  </data_reader>
</profiles>
