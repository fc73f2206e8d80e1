<?xml version="1.0" encoding="UTF-8" ?>
<!-- Benchmark-only Fast DDS profile: shared memory as the only transport (no UDP), to measure
     what dropping UDP changes (`ltl-coord bench messaging --variant shm`). Loaded through
     FASTRTPS_DEFAULT_PROFILES_FILE (Fast DDS 2.14); discovery then also runs over shared memory,
     so only participants on this host with shared memory enabled can find each other. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_only</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ltl_coord_shm_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_only</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
