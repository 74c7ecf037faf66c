<?xml version='1.0' encoding='UTF-8'?>
<!-- flm's PlotJuggler layout: `ros2 run plotjuggler plotjuggler -l
     $(ros2 pkg prefix flm_bringup)/share/flm_bringup/layouts/flm_2pairs.plotjuggler.xml`, then start
     the "ROS2 Topic Subscriber" (live, namespace /flm) or load a bag. Curves use PlotJuggler's
     ROS 2 names: /topic/field, and /topic/<joint name>/field for a JointState. -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="deflection and hub" containers="1">
   <Container>
    <DockSplitter orientation="-" count="4" sizes="0.25;0.25;0.25;0.25">
     <DockArea name="laser ranges [m] (deflection = range - 0.1 m)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" top="0.15" bottom="0.05"/>
       <limitY/>
       <curve name="/flm/laser/tip/range" color="#d62728"/>
       <curve name="/flm/laser/mid/range" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="hub angle and its reference [rad]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" top="1" bottom="0"/>
       <limitY/>
       <curve name="/flm/joint_states/hub_joint/position" color="#1f77b4"/>
       <curve name="/flm/hub/reference/hub_joint/position" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="tracking error [rad] and the trigger (hub/moving)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" top="1" bottom="-1"/>
       <limitY/>
       <curve name="tracking_error" color="#9467bd"/>
       <curve name="/flm/hub/moving/data" color="#7f7f7f"/>
      </plot>
     </DockArea>
     <DockArea name="cable tensions [N] (twin, two pairs)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="1" top="10" bottom="0"/>
       <limitY/>
       <curve name="/flm/twin/cable_tensions/pair1_pos/effort" color="#17becf"/>
       <curve name="/flm/twin/cable_tensions/pair1_neg/effort" color="#bcbd22"/>
       <curve name="/flm/twin/cable_tensions/pair2_pos/effort" color="#8c564b"/>
       <curve name="/flm/twin/cable_tensions/pair2_neg/effort" color="#e377c2"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <!-- the reference minus the measured angle, sampled at the reference's instants -->
 <customMathEquations>
  <snippet name="tracking_error">
   <global></global>
   <function>return value - v1</function>
   <linked_source>/flm/hub/reference/hub_joint/position</linked_source>
   <additional_sources>
    <v1>/flm/joint_states/hub_joint/position</v1>
   </additional_sources>
  </snippet>
 </customMathEquations>
 <previouslyLoaded_Datafiles/>
 <previouslyLoaded_Streamer name="ROS2 Topic Subscriber"/>
</root>
