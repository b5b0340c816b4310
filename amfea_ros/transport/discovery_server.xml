<?xml version="1.0" encoding="UTF-8" ?>
<!-- The suite's discovery server (fast-discovery-server -x this file; the command line gives its id, address and
     port): a server that announces a 3 s lease, renewed every second, instead of Fast DDS's 20 s.
     Why: a server restarted within the lease it announced keeps its GUID prefix (it comes from its id), so its
     clients take it for the old instance, still alive; they never announce themselves to it again, and it cannot
     introduce a process that starts later to them (measured: an evaluator started while the server was down for 5 s
     never joined). Once the lease has run out, the clients drop the server and announce themselves to whichever
     instance answers next. So a restarted server must not come back sooner than this lease
     (amfea_ros.orchestration.processes.SERVER_LEASE_S waits it out). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="amfea_discovery_server" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <discoveryProtocol>SERVER</discoveryProtocol>
            <leaseDuration><sec>3</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
