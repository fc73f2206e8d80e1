<?xml version="1.0" encoding="UTF-8" ?>
<!-- Benchmark-only Fast DDS profile without any setting (`ltl-coord bench startup --profile
     default`): set as the user's profile file, it makes the orchestrator leave its team profile
     out, so the nodes run with Fast DDS's defaults. Its one participant profile is not a default
     profile (a file without any profile makes Fast DDS log an error). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="ltl_coord_unused">
      <rtps/>
    </participant>
  </profiles>
</dds>
