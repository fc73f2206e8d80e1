<?xml version="1.0" encoding="UTF-8" ?>
<!-- Benchmark-only Fast DDS profile: UDPv4 as the only transport (no shared memory), to measure
     what the shared-memory transport changes (`ltl-coord bench messaging --transport udp`).
     Loaded through FASTRTPS_DEFAULT_PROFILES_FILE (Fast DDS 2.14). Effective only with
     ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: under LOCALHOST the rmw sets its own transports. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_only</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ltl_coord_udp_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>udp_only</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
