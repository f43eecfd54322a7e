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
    </rtps>
  </participant>
</profiles>
