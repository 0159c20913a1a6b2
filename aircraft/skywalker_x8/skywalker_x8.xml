<?xml version="1.0"?>
<!--
  Skywalker X8 flying wing, flight-identified aerodynamic model of
    B. Loew-Hansen, R. Hann, K. Gryte, T. A. Johansen, C. Deiler, "Modeling and identification of a
    small fixed-wing UAV using estimated aerodynamic angles", CEAS Aeronautical Journal 16, 501-523
    (2025), doi 10.1007/s13272-025-00816-3
  as transcribed in /work/shared/reference/skywalker_x8_facts.md section 3 (Table 1 geometry, mass
  and inertia; Table 8 coefficients; Table 9 actuators). Propulsion: the shared engine files
  Engines/motor_a40_12_kv610.xml and Engines/prop_14x8_lowhansen2025.xml (facts section 2.3).
  Property / FCS interface: aircraft/README.md. Every choice where the sources conflict or are
  silent is listed in NOTES.md next to this file.

  Units: SI in the XML (JSBSim converts). Structural frame: x aft from the nose, y right, z up.
-->
<fdm_config name="skywalker_x8" version="2.0" release="BETA">

  <fileheader>
    <author>formation testbed project</author>
    <description>Skywalker X8, Loew-Hansen et al. 2025 flight-identified aerodynamics</description>
    <version>1.0</version>
  </fileheader>

  <!-- ================================================================ METRICS -->
  <metrics>
    <!-- Table 1 (facts 3): S 0.75 m2, b 2.10 m, mean chord 0.36 m (NOT S/b = 0.357, facts 9.6) -->
    <wingarea unit="M2"> 0.75 </wingarea>
    <wingspan unit="M"> 2.10 </wingspan>
    <chord unit="M"> 0.36 </chord>
    <!-- Table 8 coefficients are referenced to the CG: the aerodynamic reference point is placed
         exactly at the CG, so no moment transfer is added by JSBSim. -->
    <location name="AERORP" unit="M">
      <x> 0.435 </x>
      <y> 0.0 </y>
      <z> 0.0 </z>
    </location>
    <location name="EYEPOINT" unit="M">
      <x> 0.05 </x>
      <y> 0.0 </y>
      <z> 0.02 </z>
    </location>
    <!-- Visual reference point at the CG as well, so position/* reports the CG position. -->
    <location name="VRP" unit="M">
      <x> 0.435 </x>
      <y> 0.0 </y>
      <z> 0.0 </z>
    </location>
  </metrics>

  <!-- ================================================================ MASS BALANCE -->
  <!--
    Table 1: m 3.364 kg, Ix 0.325, Iy 0.140, Iz 0.400, Ixz 0.029 kg m2 (principal moments
    0.140/0.315/0.410: physically consistent).
    Ixz sign: ASSUMED to be the product of inertia Ixz = +integral(x z dm) in body axes
    (x forward, z down), i.e. the aircraft-dynamics convention of Stevens-Lewis, Beard-McLain and
    Fossen in which the tensor is [[Ix,0,-Ixz],[0,Iy,0],[-Ixz,0,Iz]]. Reasons: the paper comes from
    the same NTNU group as Gryte 2018, whose code uses exactly that tensor (facts 1.1); the value is
    listed as a positive "Ixz" next to Ix/Iy/Iz as in that convention; a positive Ixz is the usual
    case (principal x axis pitched nose-down relative to body x). JSBSim's default
    negated_crossproduct_inertia="true" would interpret the XML ixz as -integral(x z dm) (facts 6.2),
    so it is switched to "false" and ixz is entered as +0.029: JSBSim's J then has -0.029 in the
    xz off-diagonal, same as the tensor above (checked with get_mass_balance().get_J()).
    CG 0.435 m behind the nose (vendor CG 430-440 mm, facts 5); only positions relative to the CG
    matter.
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
      <x> 0.435 </x>
      <y> 0.0 </y>
      <z> 0.0 </z>
    </location>
  </mass_balance>

  <!-- ================================================================ GROUND REACTIONS -->
  <!--
    Six STRUCTURE contact points (facts 6.5): under the nose, the belly, both wing tips and the
    tail, plus one on top of the centre wing so an aircraft lying inverted rests on its back.
    Positions are estimates of the X8 outline (length ~0.79 m, span over winglets 2.12 m,
    fuselage pod below the wing). Foam on grass: static friction 0.8, dynamic 0.5.
    Spring 1000 N/m (3.3 cm static deflection with the whole weight on one point), damping
    15 N s/m. Stiffer/more damped values blow up at 120 Hz (tested: 2000 N/m / 100 N s/m
    bounced a tip-strike case 2 m up and diverged to NaN): a wing-tip point sees an effective
    mass of only 1/(1/m + y^2/Ix) = 0.27 kg, and JSBSim integrates the contact force explicitly,
    so damping*dt/m_eff must stay well below 1 (here 0.46) and the tip spring frequency below
    ~0.5/dt (here 61 rad/s at 120 Hz).
    gear/wow: JSBSim sets gear/wow ONLY for BOGEY contacts (FGGroundReactions::GetWOW tests
    IsBogey() && GetWOW(), checked in 1.3.3: a belly landing on STRUCTURE contacts never sets it).
    A BOGEY measures its compression along its strut (body z), so at steep or inverted attitudes
    its force blows up: plain BOGEY skids, and even BOGEYs with a 1 N/m spring and no friction,
    diverged to NaN in 9-15 of 60 random ground impacts (tested). Each STRUCTURE point therefore
    has a co-located BOGEY "WOW sensor" with ZERO spring, damping and friction: it produces no
    force at all (0/60 divergences, identical gear forces to the STRUCTURE-only model) and its
    only job is to set gear/wow (and gear/unit[i]/WOW, i = 0..5 in the order below) whenever
    that point is below the ground.
  -->
  <ground_reactions>
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> 0.05 </x> <y> 0.0 </y> <z> -0.06 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 15 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="BELLY">
      <location unit="M"> <x> 0.4 </x> <y> 0.0 </y> <z> -0.09 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 15 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WINGTIP">
      <location unit="M"> <x> 0.62 </x> <y> -1.05 </y> <z> 0.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 15 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WINGTIP">
      <location unit="M"> <x> 0.62 </x> <y> 1.05 </y> <z> 0.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 15 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL">
      <location unit="M"> <x> 0.78 </x> <y> 0.0 </y> <z> -0.05 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 15 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TOP">
      <location unit="M"> <x> 0.4 </x> <y> 0.0 </y> <z> 0.06 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 15 </damping_coeff>
    </contact>
    <contact type="BOGEY" name="NOSE_WOW_SENSOR">
      <location unit="M"> <x> 0.05 </x> <y> 0.0 </y> <z> -0.06 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="BELLY_WOW_SENSOR">
      <location unit="M"> <x> 0.4 </x> <y> 0.0 </y> <z> -0.09 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="LEFT_WINGTIP_WOW_SENSOR">
      <location unit="M"> <x> 0.62 </x> <y> -1.05 </y> <z> 0.0 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="RIGHT_WINGTIP_WOW_SENSOR">
      <location unit="M"> <x> 0.62 </x> <y> 1.05 </y> <z> 0.0 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="TAIL_WOW_SENSOR">
      <location unit="M"> <x> 0.78 </x> <y> 0.0 </y> <z> -0.05 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="TOP_WOW_SENSOR">
      <location unit="M"> <x> 0.4 </x> <y> 0.0 </y> <z> 0.06 </z> </location>
      <static_friction> 0.0 </static_friction>
      <dynamic_friction> 0.0 </dynamic_friction>
      <rolling_friction> 0.0 </rolling_friction>
      <spring_coeff unit="N/M"> 0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 0 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
  </ground_reactions>

  <!-- ================================================================ PROPULSION -->
  <!--
    Hacker A40-12 KV610 (JSBSim brushless_dc_motor) turning the 14x8 folding pusher propeller,
    mounted at the rear of the fuselage on the body x axis through the CG, thrust along +x body
    (orient 0/0/0), so thrust produces no pitching moment. No tank: electric. JSBSim applies the
    propeller reaction torque and gyroscopic moment (see NOTES.md, "propeller torque").
  -->
  <propulsion>
    <engine file="motor_a40_12_kv610">
      <thruster file="prop_14x8_lowhansen2025">
        <location unit="M"> <x> 0.78 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
        <orient unit="DEG"> <roll> 0.0 </roll> <pitch> 0.0 </pitch> <yaw> 0.0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <!-- ================================================================ FLIGHT CONTROL -->
  <!--
    Exactly aircraft/README.md:
      delta_e = (elevator-cmd + pitch-trim-cmd) x 30 deg, delta_a = aileron-cmd x 30 deg (rad)
      left elevon = delta_e + delta_a, right = delta_e - delta_a, clipped to +-30 deg
      each elevon: 70 ms pure delay, then 2nd order 100 rad/s, zeta 0.707 (Table 9), clipped again
      virtual positions for the aero: elevator-pos = (l+r)/2, aileron-pos = (l-r)/2
      throttle: 50 ms pure delay, then first-order lag tau 0.2 s (c1 = 5), clipped 0..1
    PURE DELAYS (checked in jsbsim 1.3.3): the <delay> element is honoured ONLY by the <actuator>
    component (pure_gain, summer, fcs_function and lag_filter parse it but ignore it), so each
    delay is an actuator with nothing but a <delay>. JSBSim's ring buffer of N frames delays by
    N-1 frames (measured), and type="time" truncates t/dt to an integer at load time (70 ms ->
    8 frames -> 58 ms effective at 120 Hz). The delays are therefore given in frames for the
    testbed's 120 Hz step: elevons 9 -> 8 frames = 66.7 ms (nearest to 70 ms = 8.4 frames),
    throttle 7 -> 6 frames = 50.0 ms. At another rate use N = round(T/dt) + 1.
    Note the buffers start at zero: without JSBSim's trim (which preloads them) the first 8/6
    frames after run_ic output zero.
    Sign conventions (facts 1.4, 3; checked against Table 8): +delta_e = trailing edges down ->
    +CL (CLde +1.369) and nose-down -Cm (Cmde -0.276); +delta_a = left elevon down / right up ->
    +Cl, right wing down (Clda +0.102); delta_a = (l - r)/2 as the paper's Eq. 14 per S9/S10.
  -->
  <flight_control name="X8 elevon FCS">

    <channel name="Pitch and roll commands">
      <summer name="x8_elevator_trim_sum">
        <input>fcs/elevator-cmd-norm</input>
        <input>fcs/pitch-trim-cmd-norm</input>
        <output>fcs/x8/elevator-sum-norm</output>
      </summer>
      <pure_gain name="x8_delta_e_cmd">
        <input>fcs/x8/elevator-sum-norm</input>
        <gain>0.52359878</gain>
        <output>fcs/x8/delta-e-cmd-rad</output>
      </pure_gain>
      <pure_gain name="x8_delta_a_cmd">
        <input>fcs/aileron-cmd-norm</input>
        <gain>0.52359878</gain>
        <output>fcs/x8/delta-a-cmd-rad</output>
      </pure_gain>
    </channel>

    <channel name="Elevon mixing and servos">
      <summer name="x8_elevon_left_cmd">
        <input>fcs/x8/delta-e-cmd-rad</input>
        <input>fcs/x8/delta-a-cmd-rad</input>
        <clipto> <min>-0.52359878</min> <max>0.52359878</max> </clipto>
        <output>fcs/x8/elevon-left-cmd-rad</output>
      </summer>
      <summer name="x8_elevon_right_cmd">
        <input>fcs/x8/delta-e-cmd-rad</input>
        <input>-fcs/x8/delta-a-cmd-rad</input>
        <clipto> <min>-0.52359878</min> <max>0.52359878</max> </clipto>
        <output>fcs/x8/elevon-right-cmd-rad</output>
      </summer>

      <actuator name="x8_elevon_left_delay">
        <input>fcs/x8/elevon-left-cmd-rad</input>
        <delay type="frames">9</delay>
        <output>fcs/x8/elevon-left-delayed-rad</output>
      </actuator>
      <actuator name="x8_elevon_right_delay">
        <input>fcs/x8/elevon-right-cmd-rad</input>
        <delay type="frames">9</delay>
        <output>fcs/x8/elevon-right-delayed-rad</output>
      </actuator>

      <!-- wn^2 / (s^2 + 2 zeta wn s + wn^2), wn 100 rad/s, zeta 0.707 -->
      <second_order_filter name="x8_elevon_left_servo">
        <input>fcs/x8/elevon-left-delayed-rad</input>
        <c1>0.0</c1> <c2>0.0</c2> <c3>10000.0</c3>
        <c4>1.0</c4> <c5>141.4</c5> <c6>10000.0</c6>
        <clipto> <min>-0.52359878</min> <max>0.52359878</max> </clipto>
        <output>fcs/elevon-left-pos-rad</output>
      </second_order_filter>
      <second_order_filter name="x8_elevon_right_servo">
        <input>fcs/x8/elevon-right-delayed-rad</input>
        <c1>0.0</c1> <c2>0.0</c2> <c3>10000.0</c3>
        <c4>1.0</c4> <c5>141.4</c5> <c6>10000.0</c6>
        <clipto> <min>-0.52359878</min> <max>0.52359878</max> </clipto>
        <output>fcs/elevon-right-pos-rad</output>
      </second_order_filter>

      <!-- virtual deflections used by the aerodynamics -->
      <fcs_function name="x8_virtual_elevator">
        <function>
          <product>
            <v>0.5</v>
            <sum> <p>fcs/elevon-left-pos-rad</p> <p>fcs/elevon-right-pos-rad</p> </sum>
          </product>
        </function>
        <output>fcs/elevator-pos-rad</output>
      </fcs_function>
      <fcs_function name="x8_virtual_aileron">
        <function>
          <product>
            <v>0.5</v>
            <difference> <p>fcs/elevon-left-pos-rad</p> <p>fcs/elevon-right-pos-rad</p> </difference>
          </product>
        </function>
        <output>fcs/aileron-pos-rad</output>
      </fcs_function>
    </channel>

    <channel name="Throttle">
      <actuator name="x8_throttle_delay">
        <input>fcs/throttle-cmd-norm</input>
        <delay type="frames">7</delay>
        <output>fcs/x8/throttle-delayed-norm</output>
      </actuator>
      <lag_filter name="x8_throttle_lag">
        <input>fcs/x8/throttle-delayed-norm</input>
        <c1>5.0</c1>
        <clipto> <min>0.0</min> <max>1.0</max> </clipto>
        <output>fcs/throttle-pos-norm</output>
      </lag_filter>
    </channel>

  </flight_control>

  <!-- ================================================================ AERODYNAMICS -->
  <!--
    Loew-Hansen 2025 Table 8 (facts 3), coefficients referenced to the CG (= AERORP):
      CL = CL0 + CLa a + CLq qh + CLde de
      CD = CD0 + CDq qh + CD_CT CT + CDk1 CL + CDk2 CL^2
      Cm = Cm0 + Cma a + Cmq qh + Cmde de
      C* = C*0 + C*b b + C*p ph + C*r rh + C*da da      (* = Y, l, n)
    qh = c q/(2V), ph = b p/(2V), rh = b r/(2V) with the air-relative rates velocities/[pqr]-aero.

    DRAG FORM (facts 3, 9.13 conflict): the CL-based polar CDk1*CL + CDk2*CL^2 of S10 and S11 is
    used, not the alpha-based reading of S9. Two of the three transcriptions agree on it, the
    names k1/k2 denote induced-drag polar constants, and S10's implementation with it reproduces
    the published trim (alpha 7.5 deg vs paper 7.9 deg) and L/D 4.4. CL in the polar is the full
    lift coefficient (incl. q and elevator terms), as in S10.

    CD_CT: CT is the propeller thrust coefficient T/(rho n^2 D^4) (facts 2.3), read from JSBSim's
    propulsion/engine/thrust-coefficient, which is that same quantity (C_THRUST table of the
    propeller file at the current advance ratio).

    FORCE AXES: the source builds the forces in the stability frame (lift and drag rotated by alpha
    only) and the side force along body y: CX = -CD cos a + CL sin a, CZ = -CD sin a - CL cos a
    (facts 3, S10 code). JSBSim's LIFT/DRAG/SIDE axes are WIND axes (rotated by alpha AND beta):
    drag would act along the airspeed vector and the side force along wind y. That equals the
    source only for beta = 0; at beta != 0 the wind-axes drag gets a body-y part -D sin(b) and the
    side force a body-x part, and D cos(b) replaces D in body x (4 % at 15 deg). The identified
    coefficients belong to the source's frame, so the forces are applied here in BODY axes (X
    forward, Y right, Z down) with the source's own alpha rotation: faithful for any beta.

    OUTSIDE THE IDENTIFIED ENVELOPE (alpha about -10..+20 deg, beta +-15 deg, facts 3):
    * PyFly-style sigmoid stall blend (facts 1.6) between the identified static terms and a flat
      plate: sigma = 1 - (1 - s_hi)(1 - s_lo), s_hi = 1/(1+exp(-M (a - a_hi))),
      s_lo = 1/(1+exp(M (a - a_lo))), M = 80 /rad, a_hi = +24 deg, a_lo = -15 deg.
      sigma < 0.4 % inside -10..+20 deg, < 1e-5 at the 7.5 deg cruise point: the identified model
      is unchanged inside the envelope.
        CL = (1-sigma)(CL0 + CLa a_s) + sigma 2 sin(a)|sin(a)| cos(a) + CLq qh + CLde de
        CD = CD0 + CDq qh + CD_CT CT + (1-sigma)(CDk1 CL + CDk2 CL^2) + sigma 2 |sin(a)|^3
        Cm = (1-sigma)(Cm0 + Cma a_s) + sigma Cm_fp sin(a)|sin(a)| + Cmq qh + Cmde de,
        Cm_fp = -0.2168 (PyFly's X8 flat-plate value, facts 1.6)
    * alpha in the linear terms saturated at -25 / +35 deg (where sigma > 0.99 already), beta in all
      lateral terms saturated at +-20 deg, qh at +-0.1 (10 rad/s at 18 m/s), ph and rh at +-0.5.
      Together with the +-30 deg elevon limits and CT from a bounded table every coefficient is
      bounded for any attitude, including alpha = 90 deg, tail slides and tumbling.
  -->
  <aerodynamics>

    <!-- ===== saturated inputs -->
    <function name="aero/x8/alpha-lin-rad">
      <description>alpha saturated for the identified linear terms</description>
      <max> <v>-0.43633231</v> <min> <v>0.61086524</v> <p>aero/alpha-rad</p> </min> </max>
    </function>
    <function name="aero/x8/beta-lin-rad">
      <description>beta saturated at +-20 deg for the lateral terms</description>
      <max> <v>-0.34906585</v> <min> <v>0.34906585</v> <p>aero/beta-rad</p> </min> </max>
    </function>
    <function name="aero/x8/qhat">
      <description>c q / (2V), saturated</description>
      <max> <v>-0.1</v> <min> <v>0.1</v>
        <product> <p>aero/ci2vel</p> <p>velocities/q-aero-rad_sec</p> </product>
      </min> </max>
    </function>
    <function name="aero/x8/phat">
      <description>b p / (2V), saturated</description>
      <max> <v>-0.5</v> <min> <v>0.5</v>
        <product> <p>aero/bi2vel</p> <p>velocities/p-aero-rad_sec</p> </product>
      </min> </max>
    </function>
    <function name="aero/x8/rhat">
      <description>b r / (2V), saturated</description>
      <max> <v>-0.5</v> <min> <v>0.5</v>
        <product> <p>aero/bi2vel</p> <p>velocities/r-aero-rad_sec</p> </product>
      </min> </max>
    </function>

    <!-- ===== stall blend -->
    <function name="aero/x8/sigma-hi">
      <quotient>
        <v>1.0</v>
        <sum> <v>1.0</v>
          <exp> <product> <v>-80.0</v>
            <difference> <p>aero/alpha-rad</p> <v>0.41887902</v> </difference>
          </product> </exp>
        </sum>
      </quotient>
    </function>
    <function name="aero/x8/sigma-lo">
      <quotient>
        <v>1.0</v>
        <sum> <v>1.0</v>
          <exp> <product> <v>80.0</v>
            <difference> <p>aero/alpha-rad</p> <v>-0.26179939</v> </difference>
          </product> </exp>
        </sum>
      </quotient>
    </function>
    <function name="aero/x8/sigma">
      <description>0 = attached flow (identified model), 1 = flat plate</description>
      <difference>
        <v>1.0</v>
        <product>
          <difference> <v>1.0</v> <p>aero/x8/sigma-hi</p> </difference>
          <difference> <v>1.0</v> <p>aero/x8/sigma-lo</p> </difference>
        </product>
      </difference>
    </function>
    <function name="aero/x8/sin-abs-sin-alpha">
      <description>sin(a) |sin(a)|</description>
      <product> <sin> <p>aero/alpha-rad</p> </sin> <abs> <sin> <p>aero/alpha-rad</p> </sin> </abs> </product>
    </function>

    <!-- ===== longitudinal coefficients -->
    <function name="aero/x8/CL">
      <sum>
        <product>
          <difference> <v>1.0</v> <p>aero/x8/sigma</p> </difference>
          <sum> <v>-0.077</v> <product> <v>2.573</v> <p>aero/x8/alpha-lin-rad</p> </product> </sum>
        </product>
        <product> <p>aero/x8/sigma</p> <v>2.0</v> <p>aero/x8/sin-abs-sin-alpha</p> <cos> <p>aero/alpha-rad</p> </cos> </product>
        <product> <v>17.119</v> <p>aero/x8/qhat</p> </product>
        <product> <v>1.369</v> <p>fcs/elevator-pos-rad</p> </product>
      </sum>
    </function>
    <function name="aero/x8/CD">
      <sum>
        <v>0.058</v>
        <product> <v>0.480</v> <p>aero/x8/qhat</p> </product>
        <product> <v>-0.217</v> <p>propulsion/engine/thrust-coefficient</p> </product>
        <product>
          <difference> <v>1.0</v> <p>aero/x8/sigma</p> </difference>
          <sum>
            <product> <v>-0.034</v> <p>aero/x8/CL</p> </product>
            <product> <v>0.225</v> <p>aero/x8/CL</p> <p>aero/x8/CL</p> </product>
          </sum>
        </product>
        <product> <p>aero/x8/sigma</p> <v>2.0</v>
          <pow> <abs> <sin> <p>aero/alpha-rad</p> </sin> </abs> <v>3.0</v> </pow>
        </product>
      </sum>
    </function>
    <function name="aero/x8/Cm">
      <sum>
        <product>
          <difference> <v>1.0</v> <p>aero/x8/sigma</p> </difference>
          <sum> <v>0.027</v> <product> <v>-0.274</v> <p>aero/x8/alpha-lin-rad</p> </product> </sum>
        </product>
        <product> <p>aero/x8/sigma</p> <v>-0.2168</v> <p>aero/x8/sin-abs-sin-alpha</p> </product>
        <product> <v>-1.608</v> <p>aero/x8/qhat</p> </product>
        <product> <v>-0.276</v> <p>fcs/elevator-pos-rad</p> </product>
      </sum>
    </function>

    <!-- ===== lateral-directional coefficients -->
    <function name="aero/x8/CY">
      <sum>
        <v>0.011</v>
        <product> <v>-0.285</v> <p>aero/x8/beta-lin-rad</p> </product>
        <product> <v>-0.270</v> <p>aero/x8/phat</p> </product>
        <product> <v>0.108</v> <p>aero/x8/rhat</p> </product>
        <product> <v>0.097</v> <p>fcs/aileron-pos-rad</p> </product>
      </sum>
    </function>
    <function name="aero/x8/Cl">
      <sum>
        <v>0.007</v>
        <product> <v>-0.108</v> <p>aero/x8/beta-lin-rad</p> </product>
        <product> <v>-0.313</v> <p>aero/x8/phat</p> </product>
        <product> <v>0.037</v> <p>aero/x8/rhat</p> </product>
        <product> <v>0.102</v> <p>fcs/aileron-pos-rad</p> </product>
      </sum>
    </function>
    <function name="aero/x8/Cn">
      <sum>
        <v>-0.00063</v>
        <product> <v>0.022</v> <p>aero/x8/beta-lin-rad</p> </product>
        <product> <v>-0.009</v> <p>aero/x8/phat</p> </product>
        <product> <v>-0.050</v> <p>aero/x8/rhat</p> </product>
        <product> <v>-0.007</v> <p>fcs/aileron-pos-rad</p> </product>
      </sum>
    </function>

    <!-- ===== body-axis force coefficients (source's alpha rotation of lift and drag) -->
    <function name="aero/x8/CX">
      <difference>
        <product> <p>aero/x8/CL</p> <sin> <p>aero/alpha-rad</p> </sin> </product>
        <product> <p>aero/x8/CD</p> <cos> <p>aero/alpha-rad</p> </cos> </product>
      </difference>
    </function>
    <function name="aero/x8/CZ">
      <difference>
        <product> <v>-1.0</v> <p>aero/x8/CD</p> <sin> <p>aero/alpha-rad</p> </sin> </product>
        <product> <p>aero/x8/CL</p> <cos> <p>aero/alpha-rad</p> </cos> </product>
      </difference>
    </function>

    <!-- ===== dimensional forces (lbf) and moments (lbf ft) about the CG -->
    <axis name="X">
      <function name="aero/force/X_x8">
        <description>body x force, positive forward</description>
        <product> <p>aero/qbar-area</p> <p>aero/x8/CX</p> </product>
      </function>
    </axis>
    <axis name="Y">
      <function name="aero/force/Y_x8">
        <description>body y force, positive right</description>
        <product> <p>aero/qbar-area</p> <p>aero/x8/CY</p> </product>
      </function>
    </axis>
    <axis name="Z">
      <function name="aero/force/Z_x8">
        <description>body z force, positive down</description>
        <product> <p>aero/qbar-area</p> <p>aero/x8/CZ</p> </product>
      </function>
    </axis>
    <axis name="ROLL">
      <function name="aero/moment/Roll_x8">
        <product> <p>aero/qbar-area</p> <p>metrics/bw-ft</p> <p>aero/x8/Cl</p> </product>
      </function>
    </axis>
    <axis name="PITCH">
      <function name="aero/moment/Pitch_x8">
        <product> <p>aero/qbar-area</p> <p>metrics/cbarw-ft</p> <p>aero/x8/Cm</p> </product>
      </function>
    </axis>
    <axis name="YAW">
      <function name="aero/moment/Yaw_x8">
        <product> <p>aero/qbar-area</p> <p>metrics/bw-ft</p> <p>aero/x8/Cn</p> </product>
      </function>
    </axis>

  </aerodynamics>

</fdm_config>
