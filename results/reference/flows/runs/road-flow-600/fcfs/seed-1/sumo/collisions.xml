<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-23T17:38:52.651865+00:00 by Eclipse SUMO sumo 1.28.0
<sumoConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/sumoConfiguration.xsd">

    <input>
        <net-file value="scenarios/road/../../sumo-nets/road/crossroad.net.xml"/>
        <route-files value="results/reference/flows/runs/road-flow-600/fcfs/seed-1/sumo/routes.rou.xml"/>
    </input>

    <output>
        <precision value="6"/>
        <fcd-output value="results/reference/flows/runs/road-flow-600/fcfs/seed-1/sumo/fcd.xml"/>
        <fcd-output.acceleration value="true"/>
        <tripinfo-output value="results/reference/flows/runs/road-flow-600/fcfs/seed-1/sumo/tripinfo.xml"/>
        <collision-output value="results/reference/flows/runs/road-flow-600/fcfs/seed-1/sumo/collisions.xml"/>
    </output>

    <time>
        <end value="1200"/>
        <step-length value="0.05"/>
    </time>

    <processing>
        <collision.action value="warn"/>
        <collision.check-junctions value="true"/>
        <collision.mingap-factor value="0"/>
        <time-to-teleport value="-1"/>
        <default.speeddev value="0"/>
    </processing>

    <report>
        <log value="results/reference/flows/runs/road-flow-600/fcfs/seed-1/sumo/sumo.log"/>
        <no-step-log value="true"/>
    </report>

    <traci_server>
        <remote-port value="47977"/>
    </traci_server>

    <random_number>
        <seed value="1"/>
    </random_number>

</sumoConfiguration>
-->

<collisions xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/collision_file.xsd">
</collisions>
