<?xml version="1.0" encoding="UTF-8"?>
<!-- lab crossroad connections: every approach may go straight, left or right; no U-turns.
     Left turns carry an explicit shape: the road net's left-turn curve scaled to this lane width
     (netconvert's default curve at 0.3 m lanes keeps opposite left turns 0.1 m apart, so SUMO
     would not treat them as foes although 0.15 m wide cars overlap there).
     The shape alone is not enough: netconvert tests opposite left turns for a conflict only where
     one's centre line meets the other's border (half a lane, 0.15 m, to either side) further than
     POSITION_EPS = 0.1 m from either end of the turn, and at this scale the turns enter each
     other's band within 0.04 m of the stop line. So the two prohibitions at the end state the
     conflict explicitly, with the road net's (geometric) right of way: of two opposite left turns
     the one from the smaller edge id yields (north to south, east to west).
     contPos="0": no internal waiting point inside the box for a yielding left turn (netconvert puts
     it at a shape point 0.165 m past the stop line, where a waiting 0.3 x 0.15 m car's nose is
     already in the crossing lane and in the opposite left turn's path); left turns yield at the
     stop line.
     tests/net_conflicts.rs checks every pair of movements against the lane geometry. -->
<connections>
    <connection from="north_in" to="east_out" fromLane="0" toLane="0" contPos="0" shape="-0.15,0.3 -0.1095,0.1402 -0.0046,-0.0046 0.1402,-0.1095 0.3,-0.15"/>
    <connection from="north_in" to="south_out" fromLane="0" toLane="0"/>
    <connection from="north_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="east_in" to="south_out" fromLane="0" toLane="0" contPos="0" shape="0.3,0.15 0.1402,0.1095 -0.0046,0.0046 -0.1095,-0.1402 -0.15,-0.3"/>
    <connection from="east_in" to="west_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="north_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="south_in" to="west_out" fromLane="0" toLane="0" contPos="0" shape="0.15,-0.3 0.1095,-0.1402 0.0046,0.0046 -0.1402,0.1095 -0.3,0.15"/>
    <connection from="west_in" to="north_out" fromLane="0" toLane="0" contPos="0" shape="-0.3,-0.15 -0.1402,-0.1095 0.0046,-0.0046 0.1095,0.1402 0.15,0.3"/>
    <connection from="west_in" to="east_out" fromLane="0" toLane="0"/>
    <connection from="west_in" to="south_out" fromLane="0" toLane="0"/>
    <prohibition prohibitor="south_in->west_out" prohibited="north_in->east_out"/>
    <prohibition prohibitor="west_in->north_out" prohibited="east_in->south_out"/>
</connections>
