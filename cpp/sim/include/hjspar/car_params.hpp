// Parameters of the simulated race car (the `dynamic` model), in one documented place.
//
// The figures describe a plausible small electric race car in the class of L2R's Arrival car
// (a Roborace-style DevBot): about 1.15 t, rear-wheel drive, moderate downforce. The wheelbase,
// steering lock and accel command range are NOT here: they are the constants shared with the HJ
// nominal model (vehicle.hpp), so the two models can never disagree about them.
#pragma once

namespace hjspar {

struct CarParams {
  // --- Mass and geometry ---------------------------------------------------------------------
  double mass = 1150.0;          // kg, with driver/computer
  double yaw_inertia = 1900.0;   // kg m^2 about the vertical axis through the centre of gravity
  double cg_to_front = 1.45;     // m from the CG to the front axle; CG to rear = wheelbase - this
  double cg_height = 0.32;       // m, drives longitudinal and lateral load transfer
  double track_width = 1.60;     // m, left-right wheel spacing (per-wheel loads, wheel speeds)
  double wheel_radius = 0.33;    // m, converts wheel forces to torques and speeds to rad/s
  double front_roll_share = 0.5; // share of the lateral load transfer carried by the front axle

  // --- Tyres: a Pacejka magic-formula lateral force with a friction ellipse ------------------
  // Fy = mu(Fz) Fz sin(C atan(B a - E (B a - atan(B a)))), a the slip angle (rad).
  double tyre_b = 10.0;             // stiffness factor
  double tyre_c = 1.9;              // shape factor
  double tyre_e = 0.97;             // curvature factor
  double friction = 1.6;            // peak friction coefficient at the nominal wheel load
  double load_sensitivity = 0.12;   // mu falls by this fraction per nominal load above nominal
  double nominal_wheel_load = 3000; // N
  // ABS and traction control keep |Fx| <= this share of the axle's friction limit, leaving some
  // lateral grip under full braking (the friction ellipse shares the rest).
  double max_longitudinal_grip_share = 0.9;

  // --- Aerodynamics and resistances ------------------------------------------------------------
  double air_density = 1.2;           // kg/m^3
  double drag_area = 0.9;             // Cd * A, m^2
  double downforce_area = 2.4;        // Cl * A, m^2
  double aero_balance_front = 0.45;   // share of the downforce on the front axle
  double rolling_resistance = 0.015;  // coefficient times the normal load

  // --- Powertrain and brakes ---------------------------------------------------------------------
  // The accel command (vehicle.hpp's scaling) asks for a longitudinal force mass * a; the car
  // delivers it within these limits.
  double max_power = 300e3;          // W at the rear wheels (rear-wheel drive)
  double brake_bias_front = 0.62;    // share of the braking force on the front axle

  // --- Actuators ---------------------------------------------------------------------------------
  double steer_time_constant = 0.05;      // s, first-order lag of the front wheel angle
  double steer_rate_limit = 1.2;          // rad/s of front wheel angle
  double longitudinal_time_constant = 0.05; // s, lag of the delivered drive/brake force

  // --- Low-speed regime ------------------------------------------------------------------------
  // Below blend_speed_lo the model is kinematic (slip angles are meaningless near v = 0); above
  // blend_speed_hi it is the full dynamic model; in between the derivatives blend smoothly.
  double blend_speed_lo = 1.5;  // m/s
  double blend_speed_hi = 4.0;  // m/s
  double kinematic_relaxation = 0.05;  // s, how fast lateral velocity and yaw rate settle there

  // --- Reported attitude (telemetry only; the model is planar) -------------------------------
  double roll_gradient = 0.025;   // rad of body roll per g of lateral acceleration
  double pitch_gradient = 0.012;  // rad of body pitch per g of longitudinal acceleration

  // --- Integration -------------------------------------------------------------------------------
  int substeps = 10;  // fixed RK4 physics steps per control period (10 x 10 ms)

  // Throws std::invalid_argument naming the field when a value is out of its physical range.
  void validate() const;
};

}  // namespace hjspar
