<?xml version="1.0" encoding="UTF-8"?>
<!-- road crossroad connections: every approach may go straight, left or right; no U-turns.
     Left turns carry contPos="0": no internal waiting point inside the box, a yielding left turn
     waits at the stop line. netconvert's waiting point for the permissive left turn of a signal
     program is in the middle of the box, in the opposite left turn's path (which has the right of
     way there): the opposite left-turner drove into the waiting car (sumo-nets/README.md). -->
<connections>
    <connection from="north_in" to="east_out" fromLane="0" toLane="0" contPos="0"/>
    <connection from="north_in" to="south_out" fromLane="0" toLane="0"/>
    <connection from="north_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="south_out" fromLane="0" toLane="0" contPos="0"/>
    <connection from="east_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="west_out" fromLane="0" toLane="0" contPos="0"/>
    <connection from="west_in" to="north_out" fromLane="0" toLane="0" contPos="0"/>
    <connection from="west_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="west_in" to="south_out" fromLane="0" toLane="0"/>
</connections>
