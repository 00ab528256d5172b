<robot name="mixed">
  <link name="base"/>
  <link name="slider"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="bracket"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="wheel"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="slider"/><axis xyz="1 0 0"/><limit lower="0" upper="0.5" velocity="0.4" effort="100"/></joint>
  <joint name="mount" type="fixed"><parent link="slider"/><child link="bracket"/><origin xyz="0 0 0.05"/></joint>
  <joint name="spin" type="continuous"><parent link="bracket"/><child link="wheel"/><axis xyz="0 0 1"/><limit velocity="6" effort="5"/></joint>
</robot>
