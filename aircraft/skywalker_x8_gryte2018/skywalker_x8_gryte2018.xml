<?xml version="1.0"?>
<!--
  Skywalker X8 flying wing with the wind-tunnel / XFLR5 aerodynamic model of
  K. Gryte, R. Hann, M. Alam, J. Rohac, T. A. Johansen, T. I. Fossen, "Aerodynamic modeling of the
  Skywalker X8 fixed-wing unmanned aerial vehicle", ICUAS 2018, as carried by krisgry/x8
  (x8_param.mat, forces.m, commit 8bfb2d9).  Project facts sheet sections 1.1-1.4.

  Written for the multi-UAV testbed; it implements the interface of aircraft/README.md exactly.
  All choices where sources conflict are listed in NOTES.md next to this file.

  Units: SI throughout (JSBSim converts).  Structural frame: x aft from the nose, y right, z up.
  CG = AERORP = VRP (Gryte's coefficients are referenced to the CG, r_cg = 0).
-->
<fdm_config name="skywalker_x8_gryte2018" version="2.0" release="BETA"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>multi-UAV testbed</author>
    <filecreationdate>2026-12-14</filecreationdate>
    <version>1.0</version>
    <description>Skywalker X8, Gryte et al. 2018 aerodynamics (krisgry/x8), Loew-Hansen 2025
      motor/propeller and inertia</description>
    <reference refID="Gryte2018" author="K. Gryte et al." title="Aerodynamic modeling of the
      Skywalker X8 fixed-wing UAV (ICUAS 2018); data github.com/krisgry/x8 @8bfb2d9" date="2018"/>
    <reference refID="LowHansen2025" author="B. Loew-Hansen et al." title="Modeling and
      identification of a small fixed-wing UAV using estimated aerodynamic angles, CEAS Aeronaut. J.
      16, 501-523" date="2025"/>
  </fileheader>

  <!-- ============================================================================ METRICS -->
  <!-- facts 1.1: S 0.75 m2, b 2.10 m, c = S/b = 0.357142857 m (Gryte; Loew-Hansen uses 0.36 m). -->
  <metrics>
    <wingarea unit="M2"> 0.75 </wingarea>
    <wingspan unit="M"> 2.10 </wingspan>
    <chord unit="M"> 0.357142857 </chord>
    <htailarea unit="M2"> 0.0 </htailarea>
    <htailarm unit="M"> 0.0 </htailarm>
    <vtailarea unit="M2"> 0.0 </vtailarea>
    <vtailarm unit="M"> 0.0 </vtailarm>
    <!-- CG 0.435 m behind the nose (vendor 430-440 mm, facts 5).  Only positions relative to the CG
         matter; AERORP sits exactly on the CG because the coefficients are CG-referenced. -->
    <location name="AERORP" unit="M">
      <x> 0.435 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
    <location name="EYEPOINT" unit="M">
      <x> 0.10 </x> <y> 0.0 </y> <z> 0.03 </z>
    </location>
    <location name="VRP" unit="M">
      <x> 0.435 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </metrics>

  <!-- ======================================================================= MASS BALANCE -->
  <!--
    Mass 3.364 kg (Gryte and Loew-Hansen agree, facts 1.1 / 3).
    Inertia: Loew-Hansen 2025 Table 1 (facts 3): Ix 0.325, Iy 0.140, Iz 0.400, Ixz 0.029 kg m2.
    NOT Gryte's tensor (Jx 1.229, Jy 0.1702, Jz 0.8808, Jxz 0.9343): its principal moments
    0.1045 / 0.1702 / 2.0053 kg m2 violate the triangle inequality, so no rigid body has it
    (facts 1.1); the krisgry README itself calls it "based on very rough initial tests".  Using the
    physically consistent, flight-validated tensor of the same airframe also keeps this model's
    mass properties identical to the other project model (skywalker_x8), so the two airframes
    differ in their aerodynamics only.
    Sign: Ixz here is +integral(x z dm) in body axes (z down), Fossen / Stevens-Lewis convention,
    i.e. the tensor [[Ix,0,-Ixz],[0,Iy,0],[-Ixz,0,Iz]].  With negated_crossproduct_inertia="false"
    JSBSim takes the XML value as +integral(x z dm) (facts 6.2), so get_J() shows -0.029 off the
    diagonal (checked).  This avoids the sign error of the public JSBSim port (facts 5).
    To run Gryte's published tensor instead, replace the five values by
      ixx 1.229, iyy 0.1702, izz 0.8808, ixz 0.9343 (same attribute, same sign handling).
  -->
  <mass_balance negated_crossproduct_inertia="false">
    <ixx unit="KG*M2"> 0.325 </ixx>
    <iyy unit="KG*M2"> 0.140 </iyy>
    <izz unit="KG*M2"> 0.400 </izz>
    <ixy unit="KG*M2"> 0.0 </ixy>
    <ixz unit="KG*M2"> 0.029 </ixz>
    <iyz unit="KG*M2"> 0.0 </iyz>
    <emptywt unit="KG"> 3.364 </emptywt>
    <location name="CG" unit="M">
      <x> 0.435 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </mass_balance>

  <!-- =================================================================== GROUND REACTIONS -->
  <!--
    STRUCTURE contacts (no landing gear) carry the loads of a belly landing or an impact
    (facts 6.5); gear/wow comes from the sensor twins below.  Positions are approximate X8
    outline points (length ~0.79 m, span 2.10 m, swept wing with the tips well aft of the nose),
    z measured from the CG.  Spring/damping are sized for 3.4 kg AND for stability of JSBSim's
    explicit integrators at 120 Hz: what matters is the effective mass seen by each point,
    1/m_eff = 1/m + r^2/I (belly ~3.3 kg, nose/tail ~0.65 kg, wing tips ~0.23 kg because of the
    1.05 m roll arm), and both sqrt(k/m_eff) dt and (c/m_eff) dt must stay well below 1.
    Belly 3000 N/m / 100 N s/m (alone it carries the weight with ~11 mm compression, zeta 0.5);
    nose, tail 1000 / 20; tips 500 / 10 (zeta ~0.4, (c/m_eff) dt <= 0.36).  With 3000 / 100 at
    every point, a 2 m flat drop or a nose-in dive diverged numerically (checked).
    Friction: static 0.8, dynamic 0.5 (belly skid on grass, assumed).
  -->
  <ground_reactions>
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> 0.02 </x> <y> 0.0 </y> <z> -0.05 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="BELLY">
      <location unit="M"> <x> 0.40 </x> <y> 0.0 </y> <z> -0.08 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WINGTIP">
      <location unit="M"> <x> 0.72 </x> <y> -1.05 </y> <z> -0.01 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 10 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WINGTIP">
      <location unit="M"> <x> 0.72 </x> <y> 1.05 </y> <z> -0.01 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 10 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL">
      <location unit="M"> <x> 0.78 </x> <y> 0.0 </y> <z> -0.05 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>

    <contact type="STRUCTURE" name="TOP">
      <!-- top of the fuselage hatch: an inverted impact or rest lands on it (extra point) -->
      <location unit="M"> <x> 0.35 </x> <y> 0.0 </y> <z> 0.06 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <!-- Weight-on-wheels sensors.  JSBSim computes gear/wow from BOGEY units only
         (FGGroundReactions::GetWOW skips STRUCTURE contacts; checked in 1.3.3: resting on the
         STRUCTURE points above gives gear/wow = 0).  So each STRUCTURE point has a BOGEY twin with
         zero spring, damping and friction: it produces no force and only raises gear/wow (and
         gear/unit[6..11]/WOW, same order as above) when that point is below the ground.
         A token 1 N/m spring is NOT harmless: a BOGEY measures compression along body z, and
         with it 2 of 60 random ground impacts diverged (0 of 60 with zero spring, checked). -->
    <contact type="BOGEY" name="WOW_NOSE">
      <location unit="M"> <x> 0.02 </x> <y> 0.0 </y> <z> -0.05 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0.0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="WOW_BELLY">
      <location unit="M"> <x> 0.40 </x> <y> 0.0 </y> <z> -0.08 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0.0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="WOW_LEFT_WINGTIP">
      <location unit="M"> <x> 0.72 </x> <y> -1.05 </y> <z> -0.01 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0.0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="WOW_RIGHT_WINGTIP">
      <location unit="M"> <x> 0.72 </x> <y> 1.05 </y> <z> -0.01 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0.0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="WOW_TAIL">
      <location unit="M"> <x> 0.78 </x> <y> 0.0 </y> <z> -0.05 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0.0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="WOW_TOP">
      <location unit="M"> <x> 0.35 </x> <y> 0.0 </y> <z> 0.06 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0.0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <retractable> 0 </retractable>
    </contact>
  </ground_reactions>

  <!-- ========================================================================= PROPULSION -->
  <!--
    Not the krisgry/Gryte thrust model: that one is an Aerosonde discharge-velocity formula adapted
    from Beard and McLain with ~100 N static thrust (3x weight), not part of the paper (facts 2.1).
    Instead the project's shared Loew-Hansen 2025 motor and propeller (facts 2.3):
    Engines/motor_a40_12_kv610.xml (brushless_dc_motor, 15.8 V) + Engines/prop_14x8_lowhansen2025.xml,
    found through the engine path the adapter sets.  Pusher at the rear of the fuselage, thrust
    along +x body through the CG (no thrust pitching moment, as in Gryte's model).
    sense 1 (clockwise seen from behind looking forward) is an assumption; the sources are silent.
  -->
  <propulsion>
    <engine file="motor_a40_12_kv610">
      <!-- engine location/orient omitted: JSBSim uses only the thruster's -->
      <thruster file="prop_14x8_lowhansen2025">
        <location unit="M"> <x> 0.80 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 0 </pitch> <yaw> 0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <!-- ===================================================================== FLIGHT CONTROL -->
  <!--
    Exactly aircraft/README.md (same as the skywalker_x8 model):
      delta_e = (elevator + pitch trim) x 30 deg, delta_a = aileron x 30 deg;
      left = delta_e + delta_a, right = delta_e - delta_a, clipped +-30 deg;
      each elevon: 70 ms pure delay + 2nd order 100 rad/s, zeta 0.707, clipped +-30 deg;
      virtual positions elevator = (l+r)/2, aileron = (l-r)/2 feed the aerodynamics;
      throttle: 50 ms pure delay + lag tau 0.2 s (c1 = 5), clipped 0..1.
    Pure delays (checked in jsbsim 1.3.3): <delay> is honoured only by <actuator> and <switch>;
    filters, pure_gain, summer and fcs_function silently ignore it.  So each delay is an actuator
    with nothing but a <delay>, in front of the filter.  JSBSim sizes its ring buffer
    N = (unsigned)(delay/dt) frames at load time, and that buffer delays by N-1 frames (measured:
    a step appears N-1 frames later).  Hence the XML values are the wanted latency plus one
    120 Hz frame, rounded to stay clear of the floor:
      elevons  0.0785 s -> N 9 -> 8 frames = 66.7 ms (nearest to 70 ms at 120 Hz; 9 frames = 75 ms),
      throttle 0.059  s -> N 7 -> 6 frames = 50.0 ms.
    At other rates the latency is (floor(t/dt) - 1) dt, e.g. 240 Hz: 70.8 / 54.2 ms.
    Delay lines and filters start at 0 after load; warm the FCS up before flying from a trim
    (NOTES.md).
  -->
  <flight_control name="X8 elevon FCS">

    <channel name="Pitch and roll commands">
      <summer name="fcs/x8/pitch-cmd-sum-norm">
        <input> fcs/elevator-cmd-norm </input>
        <input> fcs/pitch-trim-cmd-norm </input>
      </summer>
      <pure_gain name="fcs/x8/delta-e-cmd-rad">
        <input> fcs/x8/pitch-cmd-sum-norm </input>
        <gain> 0.523598775598 </gain>
      </pure_gain>
      <pure_gain name="fcs/x8/delta-a-cmd-rad">
        <input> fcs/aileron-cmd-norm </input>
        <gain> 0.523598775598 </gain>
      </pure_gain>
    </channel>

    <channel name="Elevon mixing">
      <summer name="fcs/x8/elevon-left-cmd-rad">
        <input> fcs/x8/delta-e-cmd-rad </input>
        <input> fcs/x8/delta-a-cmd-rad </input>
        <clipto> <min> -0.523598775598 </min> <max> 0.523598775598 </max> </clipto>
      </summer>
      <summer name="fcs/x8/elevon-right-cmd-rad">
        <input> fcs/x8/delta-e-cmd-rad </input>
        <input> -fcs/x8/delta-a-cmd-rad </input>
        <clipto> <min> -0.523598775598 </min> <max> 0.523598775598 </max> </clipto>
      </summer>
    </channel>

    <channel name="Elevon servos">
      <!-- (c1 s^2 + c2 s + c3)/(c4 s^2 + c5 s + c6): w^2/(s^2 + 2 zeta w s + w^2) -->
      <actuator name="fcs/x8/elevon-left-delay">
        <!-- pure transport delay only: 70 ms = 8 frames at 120 Hz (see the note above) -->
        <input> fcs/x8/elevon-left-cmd-rad </input>
        <delay type="time"> 0.0785 </delay>
        <output> fcs/x8/elevon-left-delayed-rad </output>
      </actuator>
      <second_order_filter name="fcs/x8/elevon-left-servo">
        <input> fcs/x8/elevon-left-delayed-rad </input>
        <c1> 0.0 </c1> <c2> 0.0 </c2> <c3> 10000.0 </c3>
        <c4> 1.0 </c4> <c5> 141.4 </c5> <c6> 10000.0 </c6>
        <clipto> <min> -0.523598775598 </min> <max> 0.523598775598 </max> </clipto>
        <output> fcs/elevon-left-pos-rad </output>
      </second_order_filter>
      <actuator name="fcs/x8/elevon-right-delay">
        <!-- pure transport delay only: 70 ms = 8 frames at 120 Hz (see the note above) -->
        <input> fcs/x8/elevon-right-cmd-rad </input>
        <delay type="time"> 0.0785 </delay>
        <output> fcs/x8/elevon-right-delayed-rad </output>
      </actuator>
      <second_order_filter name="fcs/x8/elevon-right-servo">
        <input> fcs/x8/elevon-right-delayed-rad </input>
        <c1> 0.0 </c1> <c2> 0.0 </c2> <c3> 10000.0 </c3>
        <c4> 1.0 </c4> <c5> 141.4 </c5> <c6> 10000.0 </c6>
        <clipto> <min> -0.523598775598 </min> <max> 0.523598775598 </max> </clipto>
        <output> fcs/elevon-right-pos-rad </output>
      </second_order_filter>
    </channel>

    <channel name="Virtual deflections">
      <fcs_function name="fcs/x8/elevator-virtual-rad">
        <function>
          <product>
            <value> 0.5 </value>
            <sum> <property> fcs/elevon-left-pos-rad </property>
                  <property> fcs/elevon-right-pos-rad </property> </sum>
          </product>
        </function>
        <output> fcs/elevator-pos-rad </output>
      </fcs_function>
      <fcs_function name="fcs/x8/aileron-virtual-rad">
        <function>
          <product>
            <value> 0.5 </value>
            <difference> <property> fcs/elevon-left-pos-rad </property>
                         <property> fcs/elevon-right-pos-rad </property> </difference>
          </product>
        </function>
        <output> fcs/aileron-pos-rad </output>
      </fcs_function>
    </channel>

    <channel name="Throttle">
      <actuator name="fcs/x8/throttle-delay">
        <!-- pure transport delay only: 50 ms = 6 frames at 120 Hz (see the note above) -->
        <input> fcs/throttle-cmd-norm </input>
        <delay type="time"> 0.059 </delay>
        <output> fcs/x8/throttle-delayed-norm </output>
      </actuator>
      <lag_filter name="fcs/x8/throttle-servo">
        <input> fcs/x8/throttle-delayed-norm </input>
        <c1> 5.0 </c1>
        <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
        <output> fcs/throttle-pos-norm </output>
      </lag_filter>
    </channel>

  </flight_control>

  <!-- ====================================================================== AERODYNAMICS -->
  <!--
    Gryte 2018 / krisgry forces.m (facts 1.2, 1.3), forces in wind axes (LIFT, DRAG, SIDE),
    moments in body axes, angles in rad, rates air-relative (velocities/p|q|r-aero-rad_sec)
    normalised q^ = c q/(2V) (aero/ci2vel), p^ = b p/(2V), r^ = b r/(2V) (aero/bi2vel):
      CL = CL0 + CLa a + CLq q^ + CLde de
      CD = CD0 + CDa1 a + CDa2 a^2 + CDb1 b + CDb2 b^2 + CDq q^ + CDde de^2     (signed b, de^2)
      Cm = Cm0 + Cma a + Cmq q^ + Cmde de
      CY = CYb b + CYp p^ + CYr r^ + CYda da      (CY0 = Cl0 = Cn0 = 0, all rudder terms 0)
      Cl = Clb b + Clp p^ + Clr r^ + Clda da
      Cn = Cnb b + Cnp p^ + Cnr r^ + Cnda da      (Cnda = -0.00339, not 0.1202)
    de = fcs/elevator-pos-rad, da = fcs/aileron-pos-rad (virtual, from the servo outputs).

    Envelope bounding (NOTES.md):
    * a and b in the polynomial terms are saturated at +-20 deg (aero/x8/alpha-sat-rad,
      aero/x8/beta-sat-rad); normalised rates are clipped to +-1.
    * Stall: PyFly's sigmoid blend (facts 1.6), M = 50, alpha0 = 0.267 rad,
        sigma = (1 + e^-M(a-a0) + e^M(a+a0)) / ((1 + e^-M(a-a0))(1 + e^M(a+a0)))
              = 1 - 1/(1+e^M(a-a0)) * 1/(1+e^-M(a+a0))          (overflow-safe form used here)
      applied, as in PyFly, to the alpha-only parts (CL0 + CLa a, CDa1 a + CDa2 a^2, Cm0 + Cma a),
      which are blended into Newtonian flat-plate values 2 sgn(a) sin^2 a cos a (CL),
      2 |sin a|^3 (CD) and Cm_fp sgn(a) sin^2 a (Cm, Cm_fp = -0.2168 from PyFly); CD0 stays
      outside the blend like PyFly's parasitic CD_p, so drag never falls below CD0.  sigma < 1e-4 for |a| < 5 deg
      and < 1e-3 for |a| < 7.6 deg, so in the linear range the model is Gryte's.
  -->
  <aerodynamics>

    <!-- helper quantities (pre-functions, evaluated before the axes each frame) -->
    <function name="aero/x8/alpha-sat-rad">
      <description>alpha saturated to +-20 deg for the polynomial terms</description>
      <max> <value> -0.34906585 </value>
        <min> <property> aero/alpha-rad </property> <value> 0.34906585 </value> </min>
      </max>
    </function>

    <function name="aero/x8/beta-sat-rad">
      <description>beta saturated to +-20 deg for the polynomial terms</description>
      <max> <value> -0.34906585 </value>
        <min> <property> aero/beta-rad </property> <value> 0.34906585 </value> </min>
      </max>
    </function>

    <function name="aero/x8/stall-sigma">
      <description>PyFly / Beard-McLain stall blending function, M 50, alpha0 0.267 rad</description>
      <difference>
        <value> 1.0 </value>
        <product>
          <quotient>
            <value> 1.0 </value>
            <sum> <value> 1.0 </value>
              <exp> <product> <value> 50.0 </value>
                <difference> <property> aero/alpha-rad </property> <value> 0.267 </value> </difference>
              </product> </exp>
            </sum>
          </quotient>
          <quotient>
            <value> 1.0 </value>
            <sum> <value> 1.0 </value>
              <exp> <product> <value> -50.0 </value>
                <sum> <property> aero/alpha-rad </property> <value> 0.267 </value> </sum>
              </product> </exp>
            </sum>
          </quotient>
        </product>
      </difference>
    </function>

    <function name="aero/x8/one-minus-sigma">
      <difference> <value> 1.0 </value> <property> aero/x8/stall-sigma </property> </difference>
    </function>

    <!-- alpha-only parts, blended -->
    <function name="aero/x8/CL-alpha-part">
      <description>(1-sigma)(CL0 + CLa a) + sigma 2 sgn(a) sin^2(a) cos(a)</description>
      <sum>
        <product>
          <property> aero/x8/one-minus-sigma </property>
          <sum>
            <value> 0.08673556671610734 </value>
            <product> <value> 4.020328244000679 </value> <property> aero/x8/alpha-sat-rad </property> </product>
          </sum>
        </product>
        <product>
          <property> aero/x8/stall-sigma </property>
          <value> 2.0 </value>
          <sign> <property> aero/alpha-rad </property> </sign>
          <pow> <sin> <property> aero/alpha-rad </property> </sin> <value> 2.0 </value> </pow>
          <cos> <property> aero/alpha-rad </property> </cos>
        </product>
      </sum>
    </function>

    <function name="aero/x8/CD-alpha-part">
      <description>CD0 + (1-sigma)(CDa1 a + CDa2 a^2) + sigma 2 |sin(a)|^3</description>
      <sum>
        <value> 0.01970001181915082 </value>
        <product>
          <property> aero/x8/one-minus-sigma </property>
          <sum>
            <product> <value> 0.07909146315766297 </value> <property> aero/x8/alpha-sat-rad </property> </product>
            <product> <value> 1.0554699867680841 </value>
              <pow> <property> aero/x8/alpha-sat-rad </property> <value> 2.0 </value> </pow> </product>
          </sum>
        </product>
        <product>
          <property> aero/x8/stall-sigma </property>
          <value> 2.0 </value>
          <pow> <abs> <sin> <property> aero/alpha-rad </property> </sin> </abs> <value> 3.0 </value> </pow>
        </product>
      </sum>
    </function>

    <function name="aero/x8/Cm-alpha-part">
      <description>(1-sigma)(Cm0 + Cma a) + sigma Cm_fp sgn(a) sin^2(a)</description>
      <sum>
        <product>
          <property> aero/x8/one-minus-sigma </property>
          <sum>
            <value> 0.02275 </value>
            <product> <value> -0.4629 </value> <property> aero/x8/alpha-sat-rad </property> </product>
          </sum>
        </product>
        <product>
          <property> aero/x8/stall-sigma </property>
          <value> -0.2168 </value>
          <sign> <property> aero/alpha-rad </property> </sign>
          <pow> <sin> <property> aero/alpha-rad </property> </sin> <value> 2.0 </value> </pow>
        </product>
      </sum>
    </function>

    <!-- ................................................................ LIFT (wind axes) -->
    <axis name="LIFT">
      <function name="aero/force/CL_alpha">
        <description>Lift, alpha part incl. CL0 and stall blend</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> aero/x8/CL-alpha-part </property>
        </product>
      </function>
      <function name="aero/force/CL_q">
        <description>Lift due to pitch rate, CLq 3.87</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <value> 3.87 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/ci2vel </property> <property> velocities/q-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/force/CL_de">
        <description>Lift due to elevator, CLde 0.27807</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <value> 0.2780736201734713 </value> <property> fcs/elevator-pos-rad </property>
        </product>
      </function>
    </axis>

    <!-- ................................................................ DRAG (wind axes) -->
    <axis name="DRAG">
      <function name="aero/force/CD_alpha">
        <description>Drag, CD0 + blended alpha polynomial</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> aero/x8/CD-alpha-part </property>
        </product>
      </function>
      <function name="aero/force/CD_beta">
        <description>Drag due to sideslip, CDb1 b + CDb2 b^2 (signed beta)</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <sum>
            <product> <value> -0.005842980345415388 </value> <property> aero/x8/beta-sat-rad </property> </product>
            <product> <value> 0.14781193079241584 </value>
              <pow> <property> aero/x8/beta-sat-rad </property> <value> 2.0 </value> </pow> </product>
          </sum>
        </product>
      </function>
      <!-- CDq = 0 in Gryte's data: no term. -->
      <function name="aero/force/CD_de">
        <description>Drag due to elevator, CDde de^2</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <value> 0.06334739678180232 </value>
          <pow> <property> fcs/elevator-pos-rad </property> <value> 2.0 </value> </pow>
        </product>
      </function>
    </axis>

    <!-- ................................................................ SIDE (wind axes) -->
    <axis name="SIDE">
      <function name="aero/force/CY_beta">
        <description>Side force due to beta, CYb -0.22387</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <value> -0.22387215700254048 </value> <property> aero/x8/beta-sat-rad </property>
        </product>
      </function>
      <function name="aero/force/CY_p">
        <description>Side force due to roll rate, CYp -0.13736</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <value> -0.13735505263157893 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/force/CY_r">
        <description>Side force due to yaw rate, CYr 0.08387</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <value> 0.08386876842105263 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/force/CY_da">
        <description>Side force due to aileron, CYda 0.04328</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <value> 0.043276402502774876 </value> <property> fcs/aileron-pos-rad </property>
        </product>
      </function>
    </axis>

    <!-- ................................................................ ROLL (body axes) -->
    <axis name="ROLL">
      <function name="aero/moment/Cl_beta">
        <description>Roll moment due to beta, Clb -0.08490</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.08489628639662417 </value> <property> aero/x8/beta-sat-rad </property>
        </product>
      </function>
      <function name="aero/moment/Cl_p">
        <description>Roll damping, Clp -0.40420</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.40419799999999995 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/moment/Cl_r">
        <description>Roll moment due to yaw rate, Clr 0.05552</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.055520599999999996 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/moment/Cl_da">
        <description>Roll moment due to aileron, Clda 0.12019</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.12018814125782745 </value> <property> fcs/aileron-pos-rad </property>
        </product>
      </function>
    </axis>

    <!-- ............................................................... PITCH (body axes) -->
    <axis name="PITCH">
      <function name="aero/moment/Cm_alpha">
        <description>Pitch moment, alpha part incl. Cm0 and stall blend</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> aero/x8/Cm-alpha-part </property>
        </product>
      </function>
      <function name="aero/moment/Cm_q">
        <description>Pitch damping, Cmq -1.30124</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> -1.3012370370370372 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/ci2vel </property> <property> velocities/q-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/moment/Cm_de">
        <description>Pitch moment due to elevator, Cmde -0.2292</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> -0.2292 </value> <property> fcs/elevator-pos-rad </property>
        </product>
      </function>
    </axis>

    <!-- ................................................................. YAW (body axes) -->
    <axis name="YAW">
      <function name="aero/moment/Cn_beta">
        <description>Yaw moment due to beta, Cnb 0.0283</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.0283 </value> <property> aero/x8/beta-sat-rad </property>
        </product>
      </function>
      <function name="aero/moment/Cn_p">
        <description>Yaw moment due to roll rate, Cnp 0.00437</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.004365511578947368 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/moment/Cn_r">
        <description>Yaw damping, Cnr -0.072 (6 x XFLR5, krisgry README)</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.072 </value>
          <max> <value> -1.0 </value> <min> <value> 1.0 </value>
            <product> <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property> </product>
          </min> </max>
        </product>
      </function>
      <function name="aero/moment/Cn_da">
        <description>Yaw moment due to aileron, Cnda -0.00339</description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.00339 </value> <property> fcs/aileron-pos-rad </property>
        </product>
      </function>
    </axis>

  </aerodynamics>

</fdm_config>
