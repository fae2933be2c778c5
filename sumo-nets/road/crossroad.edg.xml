<?xml version="1.0" encoding="UTF-8"?>
<!-- road crossroad edges: <side>_in (arm end -> C) and <side>_out (C -> arm end); right-hand
     traffic; east-west (priority 2) is the major road, north-south (priority 1) the minor one. -->
<edges>
    <edge id="north_in" from="n" to="C" priority="1" numLanes="1" speed="13.89" width="5"/>
    <edge id="north_out" from="C" to="n" priority="1" numLanes="1" speed="13.89" width="5"/>
    <edge id="east_in" from="e" to="C" priority="2" numLanes="1" speed="13.89" width="5"/>
    <edge id="east_out" from="C" to="e" priority="2" numLanes="1" speed="13.89" width="5"/>
    <edge id="south_in" from="s" to="C" priority="1" numLanes="1" speed="13.89" width="5"/>
    <edge id="south_out" from="C" to="s" priority="1" numLanes="1" speed="13.89" width="5"/>
    <edge id="west_in" from="w" to="C" priority="2" numLanes="1" speed="13.89" width="5"/>
    <edge id="west_out" from="C" to="w" priority="2" numLanes="1" speed="13.89" width="5"/>
</edges>
