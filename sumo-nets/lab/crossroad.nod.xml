<?xml version="1.0" encoding="UTF-8"?>
<!-- lab crossroad: junction C at the origin, arm ends at half_box + arm_length = 3.3 m.
     lane width 0.3 m, 1 lane per direction, half_box 0.3 m, arm length 3 m.
     Regenerate the .net.xml with scripts/build-nets. -->
<nodes>
    <node id="C" x="0" y="0" type="priority" radius="0"/>
    <node id="n" x="0" y="3.3" type="dead_end"/>
    <node id="e" x="3.3" y="0" type="dead_end"/>
    <node id="s" x="0" y="-3.3" type="dead_end"/>
    <node id="w" x="-3.3" y="0" type="dead_end"/>
</nodes>
