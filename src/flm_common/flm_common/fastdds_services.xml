<?xml version="1.0" encoding="UTF-8"?>
<!-- flm's Fast DDS profile (flm_common.node_main applies it to every flm node unless the user
     gives a profiles file of their own). Only the profile named "service", which rmw_fastrtps
     (ros2/rmw_fastrtps#704) reads for one thing: how long a service waits for a client's
     response reader to be matched before sending it an answer. Its default, 100 ms, is shorter
     than discovery on a loaded machine, and the answer is then dropped ("client will not
     receive response", ros2/rmw_fastrtps#842): the request was carried out, the caller waits
     for ever. 2 s: the wait ends at once when the reader is matched, as it nearly always is. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <profiles>
        <publisher profile_name="service">
            <qos>
                <reliability>
                    <max_blocking_time>
                        <sec>2</sec>
                    </max_blocking_time>
                </reliability>
            </qos>
        </publisher>
    </profiles>
</dds>
