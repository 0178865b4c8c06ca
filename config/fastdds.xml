<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile for gpnet_ros (the default RMW, rmw_fastrtps_cpp).

  Fast DDS's built-in shared-memory transport has 0.5 MB segments; a 320x240 depth cloud
  (about 0.9 MB) does not fit, so it goes over UDP loopback in fragments, and a best-effort
  (sensor-data QoS) reader loses most of them: 1 of 20 clouds arrived in a measurement on this
  machine (docs/DESIGN_NOTES.md, "Clouds over DDS"). With 16 MB segments every cloud goes through
  shared memory between processes of one host: 20 of 20. UDP stays for peers on other hosts.

  gpnet_ros's launchers (gpnet demo, gpnet replay, the tests) point FASTRTPS_DEFAULT_PROFILES_FILE
  here unless it is already set; for nodes you start yourself:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix gpnet_ros)/share/gpnet_ros/config/fastdds.xml
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>gpnet_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <maxMessageSize>8388608</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>gpnet_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="gpnet_ros" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>gpnet_shm</transport_id>
        <transport_id>gpnet_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
