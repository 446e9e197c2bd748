<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the ACLD testbed: the graph stays on this host, enforced by the sockets.

  `source ./activate` installs it (FASTRTPS_DEFAULT_PROFILES_FILE) together with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT when the user has chosen neither a discovery
  range other than LOCALHOST nor a profile of their own. SYSTEM_DEFAULT hands the transports to
  this profile: in LOCALHOST mode rmw_fastrtps adds a shared-memory transport (segments readable
  by every user of the host) and a UDP transport on every interface of its own.

  - one transport, UDPv4, restricted to the loopback interface: every socket binds 127.0.0.1;
  - no shared-memory transport: no Fast DDS segment in /dev/shm for other users to read;
  - discovery by unicast to 127.0.0.1 only (up to 32 participants, as rmw_fastrtps allows in
    LOCALHOST mode); a unicast metatraffic locator, so that no multicast locator is created;
  - a participant lease of 5 s (announced every second): a killed node leaves the graph soon.

  To open the graph to other hosts, set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET before sourcing
  ./activate, or unset FASTRTPS_DEFAULT_PROFILES_FILE in a shell where it was installed.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>acld_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="acld_localhost" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <!-- A participant that died without a goodbye (SIGKILL, power loss) leaves the
                 graph after 5 s instead of Fast DDS's default 20 s: the beam counts the
                 publishers of its voltage topic, and holds 0 V while it sees more than one. -->
            <leaseDuration>
              <sec>5</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>1</sec>
            </leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>acld_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
