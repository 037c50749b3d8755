<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of the theodolite nodes (theodolite_common.dds says when they apply).

  A reliable writer frees the samples its readers have acknowledged when their
  ACKNACK arrives, and a reader acknowledges when it gets a HEARTBEAT. Fast DDS's
  default heartbeat period is 3 s: a 1 kHz writer then frees its whole history
  (up to the loop's depth of 1000 samples) in one go, every 3 s for each reader, for
  2 ms and more under the writer's lock, and the next publish waits for it. Every
  50 ms, each ACKNACK frees some 50 samples.

  Each sample a reliable writer sends to a reader starts that reader's NACK
  suppression timer if it is idle; with Fast DDS's default duration of 0 it fires and
  goes idle before the next sample, so every sample, for every reader, wakes the
  event thread, which then takes the writer's lock to scan the reader's unacknowledged
  samples (ReaderProxy::convert_status_on_all_changes, Fast DDS 2.14). Held for 10 ms,
  the timer stays armed and does that once per 10 ms: the loop processes spent 12-15 %
  less CPU per sample in lockstep (BENCHMARKS.md). A NACK that comes within 10 ms of
  a send is ignored and repeated at the next heartbeat (50 ms); reliability is as before.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="theodolite_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
      <nackSupressionDuration>
        <sec>0</sec>
        <nanosec>10000000</nanosec>
      </nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
