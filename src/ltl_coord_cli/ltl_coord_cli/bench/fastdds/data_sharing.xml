<?xml version="1.0" encoding="UTF-8" ?>
<!-- Benchmark-only Fast DDS profile: data-sharing delivery requested on every writer and reader
     (`ltl-coord bench messaging --variant datasharing`, with RMW_FASTRTPS_USE_QOS_FROM_XML=1, else
     rmw_fastrtps switches data-sharing off). Publication stays synchronous, the rmw's default,
     so that only the delivery differs. Fast DDS applies data-sharing to bounded types only:
     AUTOMATIC falls back to the transports for our unbounded messages. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="ltl_coord_data_sharing_writer" is_default_profile="true">
      <qos>
        <publishMode>
          <kind>SYNCHRONOUS</kind>
        </publishMode>
        <data_sharing>
          <kind>AUTOMATIC</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="ltl_coord_data_sharing_reader" is_default_profile="true">
      <qos>
        <data_sharing>
          <kind>AUTOMATIC</kind>
        </data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
  </profiles>
</dds>
