<?xml version="1.0"?>
<robot name="a1">
  <link name="trunk">
    <inertial>
      <origin xyz="0.012731 0.002186 0.000515" rpy="0 0 0"/>
      <mass value="4.713"/>
      <inertia ixx="0.01683993" ixy="8.3902e-05" ixz="0.000597679" iyy="0.056579028" iyz="2.5134e-05" izz="0.064713601"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.267 0.194 0.114"/></geometry>
    </collision>
  </link>
  <link name="FR_hip">
    <inertial>
      <origin xyz="-0.003311 -0.000635 3.1e-05" rpy="0 0 0"/>
      <mass value="0.696"/>
      <inertia ixx="0.000469246" ixy="9.409e-06" ixz="-3.42e-07" iyy="0.00080749" iyz="4.66e-07" izz="0.000552929"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.046" length="0.04"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.081 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.041" length="0.032"/></geometry>
    </collision>
  </link>
  <joint name="FR_hip_joint" type="revolute">
    <origin xyz="0.183 -0.047 0.0" rpy="0 0 0"/>
    <parent link="trunk"/>
    <child link="FR_hip"/>
    <axis xyz="1 0 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-0.802851455917" upper="0.802851455917" effort="20.0" velocity="52.4"/>
  </joint>
  <link name="FR_thigh">
    <inertial>
      <origin xyz="-0.003237 0.022327 -0.027326" rpy="0 0 0"/>
      <mass value="1.013"/>
      <inertia ixx="0.005529065" ixy="-4.825e-06" ixz="0.000343869" iyy="0.005139339" iyz="-2.2448e-05" izz="0.001367788"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.0245 0.034"/></geometry>
    </collision>
  </link>
  <joint name="FR_thigh_joint" type="revolute">
    <origin xyz="0 -0.08505 0" rpy="0 0 0"/>
    <parent link="FR_hip"/>
    <child link="FR_thigh"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-1.0471975512" upper="4.18879020479" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="FR_calf">
    <inertial>
      <origin xyz="0.006435 0.0 -0.107388" rpy="0 0 0"/>
      <mass value="0.166"/>
      <inertia ixx="0.002997972" ixy="0.0" ixz="-0.000141163" iyy="0.003014022" iyz="0.0" izz="3.2426e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.016 0.016"/></geometry>
    </collision>
  </link>
  <joint name="FR_calf_joint" type="revolute">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="FR_thigh"/>
    <child link="FR_calf"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-2.69653369433" upper="-0.916297857297" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="FR_foot">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="9.6e-06" ixy="0" ixz="0" iyy="9.6e-06" iyz="0" izz="9.6e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>
  <joint name="FR_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="FR_calf"/>
    <child link="FR_foot"/>
  </joint>
  <link name="FL_hip">
    <inertial>
      <origin xyz="-0.003311 0.000635 3.1e-05" rpy="0 0 0"/>
      <mass value="0.696"/>
      <inertia ixx="0.000469246" ixy="-9.409e-06" ixz="-3.42e-07" iyy="0.00080749" iyz="-4.66e-07" izz="0.000552929"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.046" length="0.04"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.081 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.041" length="0.032"/></geometry>
    </collision>
  </link>
  <joint name="FL_hip_joint" type="revolute">
    <origin xyz="0.183 0.047 0.0" rpy="0 0 0"/>
    <parent link="trunk"/>
    <child link="FL_hip"/>
    <axis xyz="1 0 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-0.802851455917" upper="0.802851455917" effort="20.0" velocity="52.4"/>
  </joint>
  <link name="FL_thigh">
    <inertial>
      <origin xyz="-0.003237 -0.022327 -0.027326" rpy="0 0 0"/>
      <mass value="1.013"/>
      <inertia ixx="0.005529065" ixy="4.825e-06" ixz="0.000343869" iyy="0.005139339" iyz="2.2448e-05" izz="0.001367788"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.0245 0.034"/></geometry>
    </collision>
  </link>
  <joint name="FL_thigh_joint" type="revolute">
    <origin xyz="0 0.08505 0" rpy="0 0 0"/>
    <parent link="FL_hip"/>
    <child link="FL_thigh"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-1.0471975512" upper="4.18879020479" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="FL_calf">
    <inertial>
      <origin xyz="0.006435 0.0 -0.107388" rpy="0 0 0"/>
      <mass value="0.166"/>
      <inertia ixx="0.002997972" ixy="0.0" ixz="-0.000141163" iyy="0.003014022" iyz="0.0" izz="3.2426e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.016 0.016"/></geometry>
    </collision>
  </link>
  <joint name="FL_calf_joint" type="revolute">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="FL_thigh"/>
    <child link="FL_calf"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-2.69653369433" upper="-0.916297857297" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="FL_foot">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="9.6e-06" ixy="0" ixz="0" iyy="9.6e-06" iyz="0" izz="9.6e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>
  <joint name="FL_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="FL_calf"/>
    <child link="FL_foot"/>
  </joint>
  <link name="RR_hip">
    <inertial>
      <origin xyz="0.003311 -0.000635 3.1e-05" rpy="0 0 0"/>
      <mass value="0.696"/>
      <inertia ixx="0.000469246" ixy="-9.409e-06" ixz="3.42e-07" iyy="0.00080749" iyz="4.66e-07" izz="0.000552929"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.046" length="0.04"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.081 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.041" length="0.032"/></geometry>
    </collision>
  </link>
  <joint name="RR_hip_joint" type="revolute">
    <origin xyz="-0.183 -0.047 0.0" rpy="0 0 0"/>
    <parent link="trunk"/>
    <child link="RR_hip"/>
    <axis xyz="1 0 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-0.802851455917" upper="0.802851455917" effort="20.0" velocity="52.4"/>
  </joint>
  <link name="RR_thigh">
    <inertial>
      <origin xyz="-0.003237 0.022327 -0.027326" rpy="0 0 0"/>
      <mass value="1.013"/>
      <inertia ixx="0.005529065" ixy="-4.825e-06" ixz="0.000343869" iyy="0.005139339" iyz="-2.2448e-05" izz="0.001367788"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.0245 0.034"/></geometry>
    </collision>
  </link>
  <joint name="RR_thigh_joint" type="revolute">
    <origin xyz="0 -0.08505 0" rpy="0 0 0"/>
    <parent link="RR_hip"/>
    <child link="RR_thigh"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-1.0471975512" upper="4.18879020479" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="RR_calf">
    <inertial>
      <origin xyz="0.006435 0.0 -0.107388" rpy="0 0 0"/>
      <mass value="0.166"/>
      <inertia ixx="0.002997972" ixy="0.0" ixz="-0.000141163" iyy="0.003014022" iyz="0.0" izz="3.2426e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.016 0.016"/></geometry>
    </collision>
  </link>
  <joint name="RR_calf_joint" type="revolute">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="RR_thigh"/>
    <child link="RR_calf"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-2.69653369433" upper="-0.916297857297" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="RR_foot">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="9.6e-06" ixy="0" ixz="0" iyy="9.6e-06" iyz="0" izz="9.6e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>
  <joint name="RR_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="RR_calf"/>
    <child link="RR_foot"/>
  </joint>
  <link name="RL_hip">
    <inertial>
      <origin xyz="0.003311 0.000635 3.1e-05" rpy="0 0 0"/>
      <mass value="0.696"/>
      <inertia ixx="0.000469246" ixy="9.409e-06" ixz="3.42e-07" iyy="0.00080749" iyz="-4.66e-07" izz="0.000552929"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.046" length="0.04"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.081 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.041" length="0.032"/></geometry>
    </collision>
  </link>
  <joint name="RL_hip_joint" type="revolute">
    <origin xyz="-0.183 0.047 0.0" rpy="0 0 0"/>
    <parent link="trunk"/>
    <child link="RL_hip"/>
    <axis xyz="1 0 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-0.802851455917" upper="0.802851455917" effort="20.0" velocity="52.4"/>
  </joint>
  <link name="RL_thigh">
    <inertial>
      <origin xyz="-0.003237 -0.022327 -0.027326" rpy="0 0 0"/>
      <mass value="1.013"/>
      <inertia ixx="0.005529065" ixy="4.825e-06" ixz="0.000343869" iyy="0.005139339" iyz="2.2448e-05" izz="0.001367788"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.0245 0.034"/></geometry>
    </collision>
  </link>
  <joint name="RL_thigh_joint" type="revolute">
    <origin xyz="0 0.08505 0" rpy="0 0 0"/>
    <parent link="RL_hip"/>
    <child link="RL_thigh"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-1.0471975512" upper="4.18879020479" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="RL_calf">
    <inertial>
      <origin xyz="0.006435 0.0 -0.107388" rpy="0 0 0"/>
      <mass value="0.166"/>
      <inertia ixx="0.002997972" ixy="0.0" ixz="-0.000141163" iyy="0.003014022" iyz="0.0" izz="3.2426e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.2 0.016 0.016"/></geometry>
    </collision>
  </link>
  <joint name="RL_calf_joint" type="revolute">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="RL_thigh"/>
    <child link="RL_calf"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
    <limit lower="-2.69653369433" upper="-0.916297857297" effort="55.0" velocity="28.6"/>
  </joint>
  <link name="RL_foot">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="9.6e-06" ixy="0" ixz="0" iyy="9.6e-06" iyz="0" izz="9.6e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>
  <joint name="RL_foot_fixed" type="fixed">
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <parent link="RL_calf"/>
    <child link="RL_foot"/>
  </joint>
</robot>
