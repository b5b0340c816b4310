<?xml version="1.0" encoding="UTF-8" ?>
<!-- The suite's default Fast DDS profile: Fast DDS's built-in transports, and reliable writers that announce what
     they hold every 100 ms instead of every 3 s, so a large lease fragment lost on the way is repaired at once (with
     the 3 s default one MT10 generation to 2-4 evaluators stalled for about 3 s in most rounds;
     benchmarks/genotype_delivery.py). Every node uses it unless FASTRTPS_DEFAULT_PROFILES_FILE names another. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="amfea_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
