<?xml version="1.0" encoding="UTF-8"?>
<!-- road crossroad connections: every approach may go straight, left or right; no U-turns. -->
<connections>
    <connection from="north_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="north_in" to="south_out" fromLane="0" toLane="0"/>
    <connection from="north_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="south_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="west_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="west_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="west_in" to="south_out" fromLane="0" toLane="0"/>
</connections>
