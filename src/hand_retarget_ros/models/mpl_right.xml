<!-- Right MPL-like hand for hand_retarget_ros: capsules and boxes only, no meshes.
     Palm frame: x = palmar normal, y = towards the thumb, z = wrist -> fingers.
     23 MPL joints (MPL names) + 6 actuated global DoF (3 slides + 3 hinges) = 29 position actuators.
     21 keypoint sites in MANO order (kp_*), palm centre site for E_task. -->
<mujoco model="mpl_right">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="5"/>

  <default>
    <default class="hand">
      <joint damping="0.05" armature="0.001"/>
      <geom contype="2" conaffinity="1" condim="4" friction="1.0 0.02 0.001" rgba="0.75 0.72 0.68 1" density="1100"
            solref="0.005 1" solimp="0.9 0.95 0.001"/>
      <site size="0.004" rgba="1 0.2 0.2 0.6" group="4"/>
      <position kp="2" kv="0.04" forcerange="-3 3"/>
      <default class="finger">
        <joint damping="0.03"/>
      </default>
      <default class="wrist">
        <joint damping="0.5"/>
        <position kp="20" kv="1" forcerange="-20 20"/>
      </default>
      <default class="base_slide">
        <joint type="slide" damping="20" armature="0.1"/>
        <position kp="1500" kv="60" forcerange="-150 150"/>
      </default>
      <default class="base_hinge">
        <joint type="hinge" damping="3" armature="0.02"/>
        <position kp="150" kv="6" forcerange="-40 40"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <body name="hand_base" pos="0 -0.1 0.2" childclass="hand" gravcomp="1">
      <joint name="base_x" class="base_slide" axis="1 0 0" range="-0.3 0.3"/>
      <joint name="base_y" class="base_slide" axis="0 1 0" range="-0.3 0.3"/>
      <joint name="base_z" class="base_slide" axis="0 0 1" range="-0.2 0.3"/>
      <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
      <body name="hand_rot_z" gravcomp="1">
        <joint name="base_rz" class="base_hinge" axis="0 0 1" range="-3.1416 3.1416"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="hand_rot_y" gravcomp="1">
          <joint name="base_ry" class="base_hinge" axis="0 1 0" range="-1.5 1.5"/>
          <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
          <body name="forearm" gravcomp="1">
            <joint name="base_rx" class="base_hinge" axis="1 0 0" range="-3.1416 3.1416"/>
            <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
            <!-- fixed rest orientation: palm down, fingers towards world +y, thumb towards world -x -->
            <body name="wrist_frame" quat="0.5 -0.5 0.5 0.5" gravcomp="1">
              <geom name="forearm" type="capsule" fromto="0 0 -0.09 0 0 -0.025" size="0.024" contype="0" conaffinity="0"/>
              <site name="kp_wrist" pos="0 0 0"/>
              <body name="palm" gravcomp="1">
                <joint name="wrist_PRO" class="wrist" axis="0 0 1" range="-1.57 1.57"/>
                <joint name="wrist_UDEV" class="wrist" axis="1 0 0" range="-0.26 0.79"/>
                <joint name="wrist_FLEX" class="wrist" axis="0 1 0" range="-1.0 1.0"/>
                <geom name="palm" type="box" pos="0 -0.001 0.052" size="0.013 0.041 0.044" mass="0.35"/>
                <geom name="palm_heel" type="capsule" fromto="0.004 -0.02 0.012 0.004 0.02 0.012" size="0.014" mass="0.05"/>
                <site name="palm_center" pos="0.014 -0.002 0.055"/>
                <!-- thumb: ABD swings the metacarpal from the palm plane to opposition; MCP (the CMC's second
                     axis, about the palmar normal) moves it in the palm plane, towards (+) or away from (-) the
                     index. Both axes are perpendicular to the metacarpal, so the pair is singular only with the
                     thumb parallel to the fingers (MCP ≈ 0.7), outside the range; an MCP axis in the plane of the
                     ABD axis and the metacarpal made the whole MCP = 0 edge a fold (docs/retargeting.md). -->
                <body name="thumb_meta" pos="0.008 0.024 0.022" gravcomp="1">
                  <site name="kp_thumb_cmc" pos="0 0 0"/>
                  <joint name="thumb_ABD" class="finger" axis="-0.15 0 -1" range="0 2.07"/>
                  <joint name="thumb_MCP" class="finger" axis="1 0 0" range="-0.7 0.6"/>
                  <geom type="capsule" fromto="0 0 0 0 0.0289 0.0345" size="0.011" mass="0.04"/>
                  <body name="thumb_prox" pos="0 0.0289 0.0345" gravcomp="1">
                    <site name="kp_thumb_mcp" pos="0 0 0"/>
                    <joint name="thumb_PIP" class="finger" axis="0 0.7660 -0.6428" range="0 1.6"/>
                    <geom type="capsule" fromto="0 0 0 0 0.0212 0.0253" size="0.0095" mass="0.025"/>
                    <body name="thumb_dist" pos="0 0.0212 0.0253" gravcomp="1">
                      <site name="kp_thumb_ip" pos="0 0 0"/>
                      <joint name="thumb_DIP" class="finger" axis="0 0.7660 -0.6428" range="-0.82 1.6"/>
                      <geom type="capsule" fromto="0 0 0 0 0.0141 0.0168" size="0.009" mass="0.018"/>
                      <site name="kp_thumb_tip" pos="0 0.0180 0.0214"/>
                    </body>
                  </body>
                </body>
                <body name="index_prox" pos="0 0.027 0.095" gravcomp="1">
                  <site name="kp_index_mcp" pos="0 0 0"/>
                  <joint name="index_ABD" class="finger" axis="-1 0 0" range="0 0.34"/>
                  <joint name="index_MCP" class="finger" axis="0 1 0" range="-0.35 1.6"/>
                  <geom type="capsule" fromto="0 0 0 0 0 0.045" size="0.0095" mass="0.03"/>
                  <body name="index_mid" pos="0 0 0.045" gravcomp="1">
                    <site name="kp_index_pip" pos="0 0 0"/>
                    <joint name="index_PIP" class="finger" axis="0 1 0" range="0 1.6"/>
                    <geom type="capsule" fromto="0 0 0 0 0 0.026" size="0.009" mass="0.018"/>
                    <body name="index_dist" pos="0 0 0.026" gravcomp="1">
                      <site name="kp_index_dip" pos="0 0 0"/>
                      <joint name="index_DIP" class="finger" axis="0 1 0" range="0 1.6"/>
                      <geom type="capsule" fromto="0 0 0 0 0 0.015" size="0.0085" mass="0.012"/>
                      <site name="kp_index_tip" pos="0 0 0.0235"/>
                    </body>
                  </body>
                </body>
                <body name="middle_prox" pos="0 0.008 0.098" gravcomp="1">
                  <site name="kp_middle_mcp" pos="0 0 0"/>
                  <joint name="middle_ABD" class="finger" axis="-1 0 0" range="-0.17 0.17"/>
                  <joint name="middle_MCP" class="finger" axis="0 1 0" range="-0.35 1.6"/>
                  <geom type="capsule" fromto="0 0 0 0 0 0.048" size="0.0095" mass="0.032"/>
                  <body name="middle_mid" pos="0 0 0.048" gravcomp="1">
                    <site name="kp_middle_pip" pos="0 0 0"/>
                    <joint name="middle_PIP" class="finger" axis="0 1 0" range="0 1.6"/>
                    <geom type="capsule" fromto="0 0 0 0 0 0.029" size="0.009" mass="0.02"/>
                    <body name="middle_dist" pos="0 0 0.029" gravcomp="1">
                      <site name="kp_middle_dip" pos="0 0 0"/>
                      <joint name="middle_DIP" class="finger" axis="0 1 0" range="0 1.6"/>
                      <geom type="capsule" fromto="0 0 0 0 0 0.016" size="0.0085" mass="0.012"/>
                      <site name="kp_middle_tip" pos="0 0 0.0245"/>
                    </body>
                  </body>
                </body>
                <body name="ring_prox" pos="0 -0.011 0.094" gravcomp="1">
                  <site name="kp_ring_mcp" pos="0 0 0"/>
                  <joint name="ring_ABD" class="finger" axis="1 0 0" range="0 0.34"/>
                  <joint name="ring_MCP" class="finger" axis="0 1 0" range="-0.35 1.6"/>
                  <geom type="capsule" fromto="0 0 0 0 0 0.045" size="0.009" mass="0.028"/>
                  <body name="ring_mid" pos="0 0 0.045" gravcomp="1">
                    <site name="kp_ring_pip" pos="0 0 0"/>
                    <joint name="ring_PIP" class="finger" axis="0 1 0" range="0 1.6"/>
                    <geom type="capsule" fromto="0 0 0 0 0 0.027" size="0.0085" mass="0.018"/>
                    <body name="ring_dist" pos="0 0 0.027" gravcomp="1">
                      <site name="kp_ring_dip" pos="0 0 0"/>
                      <joint name="ring_DIP" class="finger" axis="0 1 0" range="0 1.6"/>
                      <geom type="capsule" fromto="0 0 0 0 0 0.015" size="0.008" mass="0.011"/>
                      <site name="kp_ring_tip" pos="0 0 0.023"/>
                    </body>
                  </body>
                </body>
                <body name="pinky_prox" pos="0 -0.029 0.087" gravcomp="1">
                  <site name="kp_pinky_mcp" pos="0 0 0"/>
                  <joint name="pinky_ABD" class="finger" axis="1 0 0" range="0 0.34"/>
                  <joint name="pinky_MCP" class="finger" axis="0 1 0" range="-0.35 1.6"/>
                  <geom type="capsule" fromto="0 0 0 0 0 0.036" size="0.0085" mass="0.022"/>
                  <body name="pinky_mid" pos="0 0 0.036" gravcomp="1">
                    <site name="kp_pinky_pip" pos="0 0 0"/>
                    <joint name="pinky_PIP" class="finger" axis="0 1 0" range="0 1.6"/>
                    <geom type="capsule" fromto="0 0 0 0 0 0.021" size="0.008" mass="0.014"/>
                    <body name="pinky_dist" pos="0 0 0.021" gravcomp="1">
                      <site name="kp_pinky_dip" pos="0 0 0"/>
                      <joint name="pinky_DIP" class="finger" axis="0 1 0" range="0 1.6"/>
                      <geom type="capsule" fromto="0 0 0 0 0 0.013" size="0.0075" mass="0.009"/>
                      <site name="kp_pinky_tip" pos="0 0 0.0205"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="base_x" class="base_slide" joint="base_x" ctrlrange="-0.3 0.3"/>
    <position name="base_y" class="base_slide" joint="base_y" ctrlrange="-0.3 0.3"/>
    <position name="base_z" class="base_slide" joint="base_z" ctrlrange="-0.2 0.3"/>
    <position name="base_rz" class="base_hinge" joint="base_rz" ctrlrange="-3.1416 3.1416"/>
    <position name="base_ry" class="base_hinge" joint="base_ry" ctrlrange="-1.5 1.5"/>
    <position name="base_rx" class="base_hinge" joint="base_rx" ctrlrange="-3.1416 3.1416"/>
    <position name="wrist_PRO" class="wrist" joint="wrist_PRO" ctrlrange="-1.57 1.57"/>
    <position name="wrist_UDEV" class="wrist" joint="wrist_UDEV" ctrlrange="-0.26 0.79"/>
    <position name="wrist_FLEX" class="wrist" joint="wrist_FLEX" ctrlrange="-1.0 1.0"/>
    <position name="thumb_ABD" class="hand" joint="thumb_ABD" ctrlrange="0 2.07"/>
    <position name="thumb_MCP" class="hand" joint="thumb_MCP" ctrlrange="-0.7 0.6"/>
    <position name="thumb_PIP" class="hand" joint="thumb_PIP" ctrlrange="0 1.6"/>
    <position name="thumb_DIP" class="hand" joint="thumb_DIP" ctrlrange="-0.82 1.6"/>
    <position name="index_ABD" class="hand" joint="index_ABD" ctrlrange="0 0.34"/>
    <position name="index_MCP" class="hand" joint="index_MCP" ctrlrange="-0.35 1.6"/>
    <position name="index_PIP" class="hand" joint="index_PIP" ctrlrange="0 1.6"/>
    <position name="index_DIP" class="hand" joint="index_DIP" ctrlrange="0 1.6"/>
    <position name="middle_ABD" class="hand" joint="middle_ABD" ctrlrange="-0.17 0.17"/>
    <position name="middle_MCP" class="hand" joint="middle_MCP" ctrlrange="-0.35 1.6"/>
    <position name="middle_PIP" class="hand" joint="middle_PIP" ctrlrange="0 1.6"/>
    <position name="middle_DIP" class="hand" joint="middle_DIP" ctrlrange="0 1.6"/>
    <position name="ring_ABD" class="hand" joint="ring_ABD" ctrlrange="0 0.34"/>
    <position name="ring_MCP" class="hand" joint="ring_MCP" ctrlrange="-0.35 1.6"/>
    <position name="ring_PIP" class="hand" joint="ring_PIP" ctrlrange="0 1.6"/>
    <position name="ring_DIP" class="hand" joint="ring_DIP" ctrlrange="0 1.6"/>
    <position name="pinky_ABD" class="hand" joint="pinky_ABD" ctrlrange="0 0.34"/>
    <position name="pinky_MCP" class="hand" joint="pinky_MCP" ctrlrange="-0.35 1.6"/>
    <position name="pinky_PIP" class="hand" joint="pinky_PIP" ctrlrange="0 1.6"/>
    <position name="pinky_DIP" class="hand" joint="pinky_DIP" ctrlrange="0 1.6"/>
  </actuator>
</mujoco>
