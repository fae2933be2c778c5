<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-18T12:43:52.106595+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="lab/crossroad.nod.xml (junction C type traffic_light)"/>
        <edge-files value="lab/crossroad.edg.xml"/>
        <connection-files value="lab/crossroad.con.xml"/>
    </input>

    <output>
        <precision value="3"/>
        <output-file value="lab/crossroad-tls_static.net.xml"/>
        <output.street-names value="false"/>
    </output>

    <processing>
        <geometry.remove value="false"/>
        <offset.disable-normalization value="true"/>
        <lefthand value="false"/>
    </processing>

    <building_defaults>
        <default.junctions.radius value="0"/>
    </building_defaults>

    <tls_building>
        <tls.guess value="false"/>
        <tls.green.time value="4"/>
        <tls.yellow.time value="1"/>
        <tls.allred.time value="1"/>
        <tls.default-type value="static"/>
        <tls.layout value="opposites"/>
    </tls_building>

    <junctions>
        <no-internal-links value="false"/>
        <no-turnarounds value="true"/>
        <junctions.corner-detail value="0"/>
        <junctions.internal-link-detail value="5"/>
        <internal-junctions.vehicle-width value="0.15"/>
    </junctions>

    <report>
        <xml-validation value="never"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionLinkDetail="5" limitTurnSpeed="5.500" internalJunctionsVehicleWidth="0.150" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.000,0.000" convBoundary="-3.300,-3.300,3.300,3.300" origBoundary="-3.300,-3.300,3.300,3.300" projParameter="!"/>

    <edge id=":C_0" function="internal">
        <lane id=":C_0_0" index="0" speed="1.000" length="0.242" width="0.300" shape="-0.150,0.300 -0.159,0.234 -0.188,0.188 -0.234,0.159 -0.300,0.150"/>
    </edge>
    <edge id=":C_1" function="internal">
        <lane id=":C_1_0" index="0" speed="1.000" length="0.600" width="0.300" shape="-0.150,0.300 -0.150,-0.300"/>
    </edge>
    <edge id=":C_2" function="internal">
        <lane id=":C_2_0" index="0" speed="1.000" length="0.688" width="0.300" shape="-0.150,0.300 -0.110,0.140 -0.005,-0.005 0.140,-0.110 0.300,-0.150"/>
    </edge>
    <edge id=":C_3" function="internal">
        <lane id=":C_3_0" index="0" speed="1.000" length="0.242" width="0.300" shape="0.300,0.150 0.234,0.159 0.188,0.188 0.159,0.234 0.150,0.300"/>
    </edge>
    <edge id=":C_4" function="internal">
        <lane id=":C_4_0" index="0" speed="1.000" length="0.600" width="0.300" shape="0.300,0.150 -0.300,0.150"/>
    </edge>
    <edge id=":C_5" function="internal">
        <lane id=":C_5_0" index="0" speed="1.000" length="0.688" width="0.300" shape="0.300,0.150 0.140,0.110 -0.005,0.005 -0.110,-0.140 -0.150,-0.300"/>
    </edge>
    <edge id=":C_6" function="internal">
        <lane id=":C_6_0" index="0" speed="1.000" length="0.242" width="0.300" shape="0.150,-0.300 0.159,-0.234 0.188,-0.188 0.234,-0.159 0.300,-0.150"/>
    </edge>
    <edge id=":C_7" function="internal">
        <lane id=":C_7_0" index="0" speed="1.000" length="0.600" width="0.300" shape="0.150,-0.300 0.150,0.300"/>
    </edge>
    <edge id=":C_8" function="internal">
        <lane id=":C_8_0" index="0" speed="1.000" length="0.688" width="0.300" shape="0.150,-0.300 0.110,-0.140 0.005,0.005 -0.140,0.110 -0.300,0.150"/>
    </edge>
    <edge id=":C_9" function="internal">
        <lane id=":C_9_0" index="0" speed="1.000" length="0.242" width="0.300" shape="-0.300,-0.150 -0.234,-0.159 -0.188,-0.188 -0.159,-0.234 -0.150,-0.300"/>
    </edge>
    <edge id=":C_10" function="internal">
        <lane id=":C_10_0" index="0" speed="1.000" length="0.600" width="0.300" shape="-0.300,-0.150 0.300,-0.150"/>
    </edge>
    <edge id=":C_11" function="internal">
        <lane id=":C_11_0" index="0" speed="1.000" length="0.688" width="0.300" shape="-0.300,-0.150 -0.140,-0.110 0.005,-0.005 0.110,0.140 0.150,0.300"/>
    </edge>

    <edge id="east_in" from="e" to="C" priority="2">
        <lane id="east_in_0" index="0" speed="1.000" length="3.000" width="0.300" shape="3.300,0.150 0.300,0.150"/>
    </edge>
    <edge id="east_out" from="C" to="e" priority="2">
        <lane id="east_out_0" index="0" speed="1.000" length="3.000" width="0.300" shape="0.300,-0.150 3.300,-0.150"/>
    </edge>
    <edge id="north_in" from="n" to="C" priority="1">
        <lane id="north_in_0" index="0" speed="1.000" length="3.000" width="0.300" shape="-0.150,3.300 -0.150,0.300"/>
    </edge>
    <edge id="north_out" from="C" to="n" priority="1">
        <lane id="north_out_0" index="0" speed="1.000" length="3.000" width="0.300" shape="0.150,0.300 0.150,3.300"/>
    </edge>
    <edge id="south_in" from="s" to="C" priority="1">
        <lane id="south_in_0" index="0" speed="1.000" length="3.000" width="0.300" shape="0.150,-3.300 0.150,-0.300"/>
    </edge>
    <edge id="south_out" from="C" to="s" priority="1">
        <lane id="south_out_0" index="0" speed="1.000" length="3.000" width="0.300" shape="-0.150,-0.300 -0.150,-3.300"/>
    </edge>
    <edge id="west_in" from="w" to="C" priority="2">
        <lane id="west_in_0" index="0" speed="1.000" length="3.000" width="0.300" shape="-3.300,-0.150 -0.300,-0.150"/>
    </edge>
    <edge id="west_out" from="C" to="w" priority="2">
        <lane id="west_out_0" index="0" speed="1.000" length="3.000" width="0.300" shape="-0.300,0.150 -3.300,0.150"/>
    </edge>

    <tlLogic id="C" type="static" programID="0" offset="0">
        <phase duration="4"  state="rrrGGgrrrGGg"/>
        <phase duration="1"  state="rrryyyrrryyy"/>
        <phase duration="1"  state="rrrrrrrrrrrr"/>
        <phase duration="4"  state="GGgrrrGGgrrr"/>
        <phase duration="1"  state="yyyrrryyyrrr"/>
        <phase duration="1"  state="rrrrrrrrrrrr"/>
    </tlLogic>

    <junction id="C" type="traffic_light" x="0.000" y="0.000" incLanes="north_in_0 east_in_0 south_in_0 west_in_0" intLanes=":C_0_0 :C_1_0 :C_2_0 :C_3_0 :C_4_0 :C_5_0 :C_6_0 :C_7_0 :C_8_0 :C_9_0 :C_10_0 :C_11_0" shape="-0.300,0.300 0.300,0.300 0.300,-0.300 -0.300,-0.300" radius="0.000">
        <request index="0"  response="000000010000" foes="000100010000" cont="0"/>
        <request index="1"  response="111000110000" foes="111100110000" cont="0"/>
        <request index="2"  response="110111110000" foes="110111110000" cont="0"/>
        <request index="3"  response="000000000000" foes="100010000000" cont="0"/>
        <request index="4"  response="000000000000" foes="100110000111" cont="0"/>
        <request index="5"  response="111000000000" foes="111110000110" cont="0"/>
        <request index="6"  response="010000000000" foes="010000000100" cont="0"/>
        <request index="7"  response="110000111000" foes="110000111100" cont="0"/>
        <request index="8"  response="110000110011" foes="110000110111" cont="0"/>
        <request index="9"  response="000000000000" foes="000000100010" cont="0"/>
        <request index="10" response="000000000000" foes="000111100110" cont="0"/>
        <request index="11" response="000000011000" foes="000110111110" cont="0"/>
    </junction>
    <junction id="e" type="dead_end" x="3.300" y="0.000" incLanes="east_out_0" intLanes="" shape="3.300,0.000 3.300,-0.300 3.300,0.000"/>
    <junction id="n" type="dead_end" x="0.000" y="3.300" incLanes="north_out_0" intLanes="" shape="0.000,3.300 0.300,3.300 0.000,3.300"/>
    <junction id="s" type="dead_end" x="0.000" y="-3.300" incLanes="south_out_0" intLanes="" shape="0.000,-3.300 -0.300,-3.300 0.000,-3.300"/>
    <junction id="w" type="dead_end" x="-3.300" y="0.000" incLanes="west_out_0" intLanes="" shape="-3.300,0.000 -3.300,0.300 -3.300,0.000"/>

    <connection from="east_in" to="north_out" fromLane="0" toLane="0" via=":C_3_0" tl="C" linkIndex="3" dir="r" state="O"/>
    <connection from="east_in" to="west_out" fromLane="0" toLane="0" via=":C_4_0" tl="C" linkIndex="4" dir="s" state="O"/>
    <connection from="east_in" to="south_out" fromLane="0" toLane="0" contPos="0.000" shape="0.300,0.150 0.140,0.110 -0.005,0.005 -0.110,-0.140 -0.150,-0.300" via=":C_5_0" tl="C" linkIndex="5" dir="l" state="o"/>
    <connection from="north_in" to="west_out" fromLane="0" toLane="0" via=":C_0_0" tl="C" linkIndex="0" dir="r" state="o"/>
    <connection from="north_in" to="south_out" fromLane="0" toLane="0" via=":C_1_0" tl="C" linkIndex="1" dir="s" state="o"/>
    <connection from="north_in" to="east_out" fromLane="0" toLane="0" contPos="0.000" shape="-0.150,0.300 -0.110,0.140 -0.005,-0.005 0.140,-0.110 0.300,-0.150" via=":C_2_0" tl="C" linkIndex="2" dir="l" state="o"/>
    <connection from="south_in" to="east_out" fromLane="0" toLane="0" via=":C_6_0" tl="C" linkIndex="6" dir="r" state="o"/>
    <connection from="south_in" to="north_out" fromLane="0" toLane="0" via=":C_7_0" tl="C" linkIndex="7" dir="s" state="o"/>
    <connection from="south_in" to="west_out" fromLane="0" toLane="0" contPos="0.000" shape="0.150,-0.300 0.110,-0.140 0.005,0.005 -0.140,0.110 -0.300,0.150" via=":C_8_0" tl="C" linkIndex="8" dir="l" state="o"/>
    <connection from="west_in" to="south_out" fromLane="0" toLane="0" via=":C_9_0" tl="C" linkIndex="9" dir="r" state="O"/>
    <connection from="west_in" to="east_out" fromLane="0" toLane="0" via=":C_10_0" tl="C" linkIndex="10" dir="s" state="O"/>
    <connection from="west_in" to="north_out" fromLane="0" toLane="0" contPos="0.000" shape="-0.300,-0.150 -0.140,-0.110 0.005,-0.005 0.110,0.140 0.150,0.300" via=":C_11_0" tl="C" linkIndex="11" dir="l" state="o"/>

    <connection from=":C_0" to="west_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":C_1" to="south_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_2" to="east_out" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":C_3" to="north_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":C_4" to="west_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_5" to="south_out" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":C_6" to="east_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":C_7" to="north_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_8" to="west_out" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":C_9" to="south_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":C_10" to="east_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_11" to="north_out" fromLane="0" toLane="0" dir="l" state="M"/>

    <prohibition prohibitor="west_in->north_out" prohibited="east_in->south_out"/>
    <prohibition prohibitor="south_in->west_out" prohibited="north_in->east_out"/>
</net>
