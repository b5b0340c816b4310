<?xml version="1.0" encoding="UTF-8" ?>
<!-- Optional Fast DDS profile: a large shared-memory transport for genotype batches between processes of one host
     (UDPv4 kept for other hosts). Each participant maps a 100 MB segment in /dev/shm. Reliable writers announce
     every 100 ms, as in fastdds_default.xml.
     Use: FASTRTPS_DEFAULT_PROFILES_FILE=(this file), or the shm flag of bringup.py. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>amfea_shm</transport_id>
      <type>SHM</type>
      <segment_size>104857600</segment_size>
      <maxMessageSize>67108864</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>amfea_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="amfea_large_shm" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>amfea_shm</transport_id>
        <transport_id>amfea_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="amfea_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
