"""
The racing simulator: car models, scenery, camera, L2R episodes
"""
from __future__ import annotations
import collections.abc
import hjspar._core
import numpy
import numpy.typing
import typing
__all__: list[str] = ['ActionError', 'Camera', 'CameraOptions', 'Car', 'CarParams', 'CarState', 'Race', 'RaceConfig', 'SceneOptions', 'StepResult', 'Termination', 'TrackScene', 'VectorRace']
class ActionError(ValueError):
    pass
class CarParams:
    """
    Parameters of the dynamic car (cpp/sim/include/hjspar/car_params.hpp)
    """
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def aero_balance_front(self) -> float:
        ...
    @aero_balance_front.setter
    def aero_balance_front(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def air_density(self) -> float:
        ...
    @air_density.setter
    def air_density(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def blend_speed_hi(self) -> float:
        ...
    @blend_speed_hi.setter
    def blend_speed_hi(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def blend_speed_lo(self) -> float:
        ...
    @blend_speed_lo.setter
    def blend_speed_lo(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def brake_bias_front(self) -> float:
        ...
    @brake_bias_front.setter
    def brake_bias_front(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def cg_height(self) -> float:
        ...
    @cg_height.setter
    def cg_height(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def cg_to_front(self) -> float:
        ...
    @cg_to_front.setter
    def cg_to_front(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def downforce_area(self) -> float:
        ...
    @downforce_area.setter
    def downforce_area(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def drag_area(self) -> float:
        ...
    @drag_area.setter
    def drag_area(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def friction(self) -> float:
        ...
    @friction.setter
    def friction(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def front_roll_share(self) -> float:
        ...
    @front_roll_share.setter
    def front_roll_share(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def kinematic_relaxation(self) -> float:
        ...
    @kinematic_relaxation.setter
    def kinematic_relaxation(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def load_sensitivity(self) -> float:
        ...
    @load_sensitivity.setter
    def load_sensitivity(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def longitudinal_time_constant(self) -> float:
        ...
    @longitudinal_time_constant.setter
    def longitudinal_time_constant(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def mass(self) -> float:
        ...
    @mass.setter
    def mass(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_longitudinal_grip_share(self) -> float:
        ...
    @max_longitudinal_grip_share.setter
    def max_longitudinal_grip_share(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_power(self) -> float:
        ...
    @max_power.setter
    def max_power(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def nominal_wheel_load(self) -> float:
        ...
    @nominal_wheel_load.setter
    def nominal_wheel_load(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def pitch_gradient(self) -> float:
        ...
    @pitch_gradient.setter
    def pitch_gradient(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def roll_gradient(self) -> float:
        ...
    @roll_gradient.setter
    def roll_gradient(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def rolling_resistance(self) -> float:
        ...
    @rolling_resistance.setter
    def rolling_resistance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def steer_rate_limit(self) -> float:
        ...
    @steer_rate_limit.setter
    def steer_rate_limit(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def steer_time_constant(self) -> float:
        ...
    @steer_time_constant.setter
    def steer_time_constant(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def substeps(self) -> int:
        ...
    @substeps.setter
    def substeps(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def track_width(self) -> float:
        ...
    @track_width.setter
    def track_width(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tyre_b(self) -> float:
        ...
    @tyre_b.setter
    def tyre_b(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tyre_c(self) -> float:
        ...
    @tyre_c.setter
    def tyre_c(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tyre_e(self) -> float:
        ...
    @tyre_e.setter
    def tyre_e(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def wheel_radius(self) -> float:
        ...
    @wheel_radius.setter
    def wheel_radius(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def yaw_inertia(self) -> float:
        ...
    @yaw_inertia.setter
    def yaw_inertia(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class CarState:
    """
    What the car reports (body frame x forward, y left)
    """
    @property
    def ax(self) -> float:
        ...
    @property
    def ay(self) -> float:
        ...
    @property
    def longitudinal_force(self) -> float:
        ...
    @property
    def psi(self) -> float:
        ...
    @property
    def speed(self) -> float:
        ...
    @property
    def steer(self) -> float:
        ...
    @property
    def time(self) -> float:
        ...
    @property
    def vx(self) -> float:
        ...
    @property
    def vy(self) -> float:
        ...
    @property
    def wheel_brake(self) -> typing.Annotated[list[float], "FixedSize(4)"]:
        ...
    @property
    def wheel_speed(self) -> typing.Annotated[list[float], "FixedSize(4)"]:
        ...
    @property
    def wheel_torque(self) -> typing.Annotated[list[float], "FixedSize(4)"]:
        ...
    @property
    def x(self) -> float:
        ...
    @property
    def y(self) -> float:
        ...
    @property
    def yaw_rate(self) -> float:
        ...
class Car:
    """
    One car: dynamics='dynamic' (default) or 'kinematic' (the HJ nominal model)
    """
    def __init__(self, dynamics: str = 'dynamic', params: CarParams = ...) -> None:
        ...
    def l2r_state(self, track_id: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> numpy.typing.NDArray[numpy.float32]:
        ...
    def reset(self, x: typing.SupportsFloat | typing.SupportsIndex, y: typing.SupportsFloat | typing.SupportsIndex, psi: typing.SupportsFloat | typing.SupportsIndex, speed: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> None:
        ...
    def rollout(self, actions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64]) -> numpy.typing.NDArray[numpy.float64]:
        """
        Steps through the actions (N, 2); returns [x, y, v, psi] after each step (N, 4)
        """
    def step(self, steer: typing.SupportsFloat | typing.SupportsIndex, accel: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def dynamics(self) -> str:
        ...
    @property
    def params(self) -> CarParams:
        ...
    @property
    def state(self) -> CarState:
        ...
class SceneOptions:
    """
    What the scenery looks like (cpp/sim/include/hjspar/scene.hpp)
    """
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def curb_min_curvature(self) -> float:
        ...
    @curb_min_curvature.setter
    def curb_min_curvature(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def curb_stripe_length(self) -> float:
        ...
    @curb_stripe_length.setter
    def curb_stripe_length(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def curb_width(self) -> float:
        ...
    @curb_width.setter
    def curb_width(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def edge_line_width(self) -> float:
        ...
    @edge_line_width.setter
    def edge_line_width(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def margin(self) -> float:
        ...
    @margin.setter
    def margin(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def resolution(self) -> float:
        ...
    @resolution.setter
    def resolution(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def runoff(self) -> float:
        ...
    @runoff.setter
    def runoff(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def wall_height(self) -> float:
        ...
    @wall_height.setter
    def wall_height(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class TrackScene:
    """
    The track's top-down scenery raster
    """
    @typing.overload
    def __init__(self, track: hjspar._core.Track, options: SceneOptions = ...) -> None:
        ...
    @typing.overload
    def __init__(self, track_csv: str, options: SceneOptions = ...) -> None:
        ...
    def birdseye(self, centre_x: typing.SupportsFloat | typing.SupportsIndex, centre_y: typing.SupportsFloat | typing.SupportsIndex, metres_per_pixel: typing.SupportsFloat | typing.SupportsIndex, width: typing.SupportsInt | typing.SupportsIndex, height: typing.SupportsInt | typing.SupportsIndex, cars: collections.abc.Sequence[typing.Annotated[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], "FixedSize(3)"]] = []) -> numpy.typing.NDArray[numpy.uint8]:
        """
        North-up top view (height, width, 3) with the footprints of cars given as (x, y, psi)
        """
    def material_at(self, x: typing.SupportsFloat | typing.SupportsIndex, y: typing.SupportsFloat | typing.SupportsIndex) -> int:
        """
        The Material id (0 asphalt .. 7 sky) of the ground at (x, y)
        """
    @property
    def options(self) -> SceneOptions:
        ...
    @property
    def origin(self) -> tuple[float, float]:
        ...
    @property
    def shape(self) -> tuple[int, int]:
        ...
    @property
    def stored_cells(self) -> int:
        ...
class CameraOptions:
    """
    The front camera (cpp/sim/include/hjspar/camera.hpp)
    """
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def antialias_distance(self) -> float:
        ...
    @antialias_distance.setter
    def antialias_distance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def forward(self) -> float:
        ...
    @forward.setter
    def forward(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def fov_deg(self) -> float:
        ...
    @fov_deg.setter
    def fov_deg(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def haze_distance(self) -> float:
        ...
    @haze_distance.setter
    def haze_distance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def height(self) -> int:
        ...
    @height.setter
    def height(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def max_distance(self) -> float:
        ...
    @max_distance.setter
    def max_distance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def mount_height(self) -> float:
        ...
    @mount_height.setter
    def mount_height(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def width(self) -> int:
        ...
    @width.setter
    def width(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
class Camera:
    """
    Renders the front camera's view of a TrackScene
    """
    def __init__(self, options: CameraOptions = ...) -> None:
        ...
    def render(self, scene: TrackScene, x: typing.SupportsFloat | typing.SupportsIndex, y: typing.SupportsFloat | typing.SupportsIndex, psi: typing.SupportsFloat | typing.SupportsIndex, segmentation: bool = False) -> typing.Any:
        """
        RGB frame (height, width, 3) uint8, or (rgb, material ids) with segmentation=True
        """
    @property
    def options(self) -> CameraOptions:
        ...
class Termination:
    """
    Members:
    
      none
    
      success
    
      out_of_bounds
    
      stuck
    
      not_progressing
    """
    __members__: typing.ClassVar[dict[str, Termination]]
    none: typing.ClassVar[Termination]
    not_progressing: typing.ClassVar[Termination]
    out_of_bounds: typing.ClassVar[Termination]
    stuck: typing.ClassVar[Termination]
    success: typing.ClassVar[Termination]
    @typing.overload
    def __eq__(self, other: Termination) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: Termination) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class RaceConfig:
    """
    The L2R episode's constants (cpp/sim/include/hjspar/race.hpp)
    """
    car: CarParams
    dynamics: str
    training: bool
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        ...
    @property
    def bonus_distance(self) -> float:
        ...
    @bonus_distance.setter
    def bonus_distance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def centreline_bonus(self) -> float:
        ...
    @centreline_bonus.setter
    def centreline_bonus(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def index_spacing(self) -> float:
        ...
    @index_spacing.setter
    def index_spacing(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def laps(self) -> int:
        ...
    @laps.setter
    def laps(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def max_steps(self) -> int:
        ...
    @max_steps.setter
    def max_steps(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def min_progress_indices(self) -> int:
        ...
    @min_progress_indices.setter
    def min_progress_indices(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def out_of_bounds_corners(self) -> int:
        ...
    @out_of_bounds_corners.setter
    def out_of_bounds_corners(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def out_of_bounds_penalty_max(self) -> float:
        ...
    @out_of_bounds_penalty_max.setter
    def out_of_bounds_penalty_max(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def out_of_bounds_penalty_min(self) -> float:
        ...
    @out_of_bounds_penalty_min.setter
    def out_of_bounds_penalty_min(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def out_of_bounds_speed_gain(self) -> float:
        ...
    @out_of_bounds_speed_gain.setter
    def out_of_bounds_speed_gain(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def progress_check_step(self) -> int:
        ...
    @progress_check_step.setter
    def progress_check_step(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def spawn_poses(self) -> int:
        ...
    @spawn_poses.setter
    def spawn_poses(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def spawn_seed(self) -> int:
        ...
    @spawn_seed.setter
    def spawn_seed(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def spawn_speed(self) -> float:
        ...
    @spawn_speed.setter
    def spawn_speed(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def start_line_probability(self) -> float:
        ...
    @start_line_probability.setter
    def start_line_probability(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def stuck_steps(self) -> int:
        ...
    @stuck_steps.setter
    def stuck_steps(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def track_id(self) -> float:
        ...
    @track_id.setter
    def track_id(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class StepResult:
    """
    What one step reports besides the observation
    """
    @property
    def corners_off(self) -> int:
        ...
    @property
    def cost(self) -> float:
        ...
    @property
    def laps_completed(self) -> int:
        ...
    @property
    def lateral(self) -> float:
        ...
    @property
    def lx(self) -> float:
        ...
    @property
    def progress_indices(self) -> int:
        ...
    @property
    def progress_m(self) -> float:
        ...
    @property
    def reason(self) -> str:
        ...
    @property
    def reward(self) -> float:
        ...
    @property
    def s(self) -> float:
        ...
    @property
    def steps(self) -> int:
        ...
    @property
    def terminated(self) -> bool:
        ...
    @property
    def track_heading(self) -> float:
        ...
    @property
    def truncated(self) -> bool:
        ...
    @property
    def violation(self) -> bool:
        ...
class Race:
    """
    One car on a track with L2R's episode rules
    """
    @typing.overload
    def __init__(self, track: hjspar._core.Track, scene: TrackScene, config: RaceConfig = ..., camera: CameraOptions = ...) -> None:
        ...
    @typing.overload
    def __init__(self, track_csv: str, scene: TrackScene, config: RaceConfig = ..., camera: CameraOptions = ...) -> None:
        ...
    def observe(self, image: typing.Any = None, speed: typing.Any = None, state: typing.Any = None, segmentation: typing.Any = None) -> None:
        """
        Writes the observation into the given buffers (uint8 (H, W, 3), float32 (1,), float32 (30,))
        """
    def reset(self, seed: typing.SupportsInt | typing.SupportsIndex) -> StepResult:
        ...
    def reset_at(self, s: typing.SupportsFloat | typing.SupportsIndex, speed: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> StepResult:
        ...
    def respawn(self) -> StepResult:
        ...
    def step(self, steer: typing.SupportsFloat | typing.SupportsIndex, accel: typing.SupportsFloat | typing.SupportsIndex) -> StepResult:
        ...
    def step_observe(self, steer: typing.SupportsFloat | typing.SupportsIndex, accel: typing.SupportsFloat | typing.SupportsIndex, image: numpy.ndarray, speed: numpy.ndarray, state: numpy.ndarray, segmentation: typing.Any = None) -> StepResult:
        """
        step() then observe() in one call (one render fills image and segmentation)
        """
    @property
    def camera(self) -> Camera:
        ...
    @property
    def car(self) -> Car:
        ...
    @property
    def config(self) -> RaceConfig:
        ...
    @property
    def footprint(self) -> typing.Annotated[list[typing.Annotated[list[float], "FixedSize(2)"]], "FixedSize(4)"]:
        ...
    @property
    def lap_times(self) -> list[float]:
        ...
    @property
    def last(self) -> StepResult:
        ...
    @property
    def scene(self) -> TrackScene:
        ...
    @property
    def spawn_arc_lengths(self) -> list[float]:
        ...
    @property
    def track(self) -> hjspar._core.Track:
        ...
class VectorRace:
    """
    N races on one track stepped together in C++ (OpenMP, GIL released)
    """
    @typing.overload
    def __init__(self, track: hjspar._core.Track, scene: TrackScene, config: RaceConfig, camera: CameraOptions, count: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @typing.overload
    def __init__(self, track_csv: str, scene: TrackScene, config: RaceConfig, camera: CameraOptions, count: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def observe(self, images: numpy.ndarray, speeds: numpy.ndarray, states: numpy.ndarray) -> None:
        ...
    def race(self, i: typing.SupportsInt | typing.SupportsIndex) -> Race:
        ...
    def reset(self, seeds: typing.Annotated[numpy.typing.ArrayLike, numpy.uint64]) -> dict:
        """
        Resets every race; returns a dict of arrays (as step)
        """
    def step(self, actions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64]) -> dict:
        """
        Steps every race; returns a dict of arrays: reward, terminated, truncated, lx, cost, corners_off, violation, progress_m, s, lateral, laps_completed, steps, state (N, 4), termination, autoreset
        """
    @property
    def size(self) -> int:
        ...
    @property
    def threads(self) -> int:
        """
        OpenMP threads the races are spread over (set 0 for OpenMP's default)
        """
    @threads.setter
    def threads(self, arg1: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
