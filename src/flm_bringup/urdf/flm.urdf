<?xml version="1.0"?>
<robot name="flm">
  <material name="housing">
    <color rgba="0.2 0.2 0.2 1" />
  </material>
  <material name="steel">
    <color rgba="0.75 0.75 0.8 1" />
  </material>
  <material name="laser">
    <color rgba="0.9 0.1 0.1 1" />
  </material>
  <material name="anchor">
    <color rgba="0.1 0.4 0.9 1" />
  </material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.054" rpy="0 0 0" />
      <geometry>
        <box size="0.054 0.054 0.108" />
      </geometry>
      <material name="housing" />
    </visual>
  </link>
  <link name="hub_link">
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.5 0.0015 0.03" />
      </geometry>
      <material name="steel" />
    </visual>
  </link>
  <joint name="hub_joint" type="revolute">
    <parent link="base_link" />
    <child link="hub_link" />
    <origin xyz="0 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-1.57079632679" upper="1.57079632679" velocity="2" effort="25.3" />
  </joint>
  <link name="laser_tip">
    <visual>
      <origin xyz="-0.02 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.04 0.02 0.03" />
      </geometry>
      <material name="laser" />
    </visual>
  </link>
  <joint name="laser_tip_joint" type="fixed">
    <parent link="hub_link" />
    <child link="laser_tip" />
    <origin xyz="0.5 -0.1 0" rpy="0 0 1.57079632679" />
  </joint>
  <link name="laser_mid">
    <visual>
      <origin xyz="-0.02 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.04 0.02 0.03" />
      </geometry>
      <material name="laser" />
    </visual>
  </link>
  <joint name="laser_mid_joint" type="fixed">
    <parent link="hub_link" />
    <child link="laser_mid" />
    <origin xyz="0.3 -0.1 0" rpy="0 0 1.57079632679" />
  </joint>
  <link name="cable_hub_pos">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.004" />
      </geometry>
      <material name="anchor" />
    </visual>
  </link>
  <joint name="cable_hub_pos_joint" type="fixed">
    <parent link="hub_link" />
    <child link="cable_hub_pos" />
    <origin xyz="0 0.07 0" rpy="0 0 0" />
  </joint>
  <link name="cable_hub_neg">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.004" />
      </geometry>
      <material name="anchor" />
    </visual>
  </link>
  <joint name="cable_hub_neg_joint" type="fixed">
    <parent link="hub_link" />
    <child link="cable_hub_neg" />
    <origin xyz="0 -0.07 0" rpy="0 0 0" />
  </joint>
  <link name="cable_tip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.004" />
      </geometry>
      <material name="anchor" />
    </visual>
  </link>
  <joint name="cable_tip_joint" type="fixed">
    <parent link="hub_link" />
    <child link="cable_tip" />
    <origin xyz="0.5 0 0" rpy="0 0 0" />
  </joint>
  <link name="cable_second">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <sphere radius="0.004" />
      </geometry>
      <material name="anchor" />
    </visual>
  </link>
  <joint name="cable_second_joint" type="fixed">
    <parent link="hub_link" />
    <child link="cable_second" />
    <origin xyz="0.3 0 0" rpy="0 0 0" />
  </joint>
</robot>
