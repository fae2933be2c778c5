<?xml version="1.0" encoding="UTF-8"?>
<!-- road crossroad: junction C at the origin, arm ends at half_box + arm_length = 105 m.
     lane width 5 m, 1 lane per direction, half_box 5 m, arm length 100 m.
     Regenerate the .net.xml with scripts/build-nets. -->
<nodes>
    <node id="C" x="0" y="0" type="priority" radius="0"/>
    <node id="n" x="0" y="105" type="dead_end"/>
    <node id="e" x="105" y="0" type="dead_end"/>
    <node id="s" x="0" y="-105" type="dead_end"/>
    <node id="w" x="-105" y="0" type="dead_end"/>
</nodes>
