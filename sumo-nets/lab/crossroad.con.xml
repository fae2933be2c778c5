<?xml version="1.0" encoding="UTF-8"?>
<!-- lab crossroad connections: every approach may go straight, left or right; no U-turns.
     Left turns carry an explicit shape: the road net's left-turn curve scaled to this lane width
     (netconvert's default curve at 0.3 m lanes keeps opposite left turns 0.1 m apart, so SUMO
     would not treat them as foes although 0.15 m wide cars overlap there). -->
<connections>
    <connection from="north_in" to="east_out" fromLane="0" toLane="0" shape="-0.15,0.3 -0.1095,0.1402 -0.0046,-0.0046 0.1402,-0.1095 0.3,-0.15"/>
    <connection from="north_in" to="south_out" fromLane="0" toLane="0"/>
    <connection from="north_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="south_out" fromLane="0" toLane="0" shape="0.3,0.15 0.1402,0.1095 -0.0046,0.0046 -0.1095,-0.1402 -0.15,-0.3"/>
    <connection from="east_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="west_out" fromLane="0" toLane="0" shape="0.15,-0.3 0.1095,-0.1402 0.0046,0.0046 -0.1402,0.1095 -0.3,0.15"/>
    <connection from="west_in" to="north_out" fromLane="0" toLane="0" shape="-0.3,-0.15 -0.1402,-0.1095 0.0046,-0.0046 0.1095,0.1402 0.15,0.3"/>
    <connection from="west_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="west_in" to="south_out" fromLane="0" toLane="0"/>
</connections>
