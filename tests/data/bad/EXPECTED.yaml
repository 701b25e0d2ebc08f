# Every file in tests/data/bad must fail to load with a ScenarioError whose .field equals
# the value below ("" means the whole file is at fault), whose .source is the file path,
# and whose message is one line that says how to fix it.  Comments say what is broken.
altitude_nan.yaml: "altitude"  # YAML .nan altitude
arrival_radius_negative.json: "goals[0].arrival_radius"  # a negative arrival_radius
arrival_radius_zero.yaml: "goals[1].arrival_radius"  # arrival_radius of 0
arrival_time_negative.json: "arrival_time"  # a negative arrival_time
arrival_time_word.yaml: "arrival_time"  # arrival_time as a word
arrival_time_zero.yaml: "arrival_time"  # arrival_time of 0 s
binary_nul.yaml: ""  # valid UTF-8 but with NUL bytes: a binary file
binary_random.yaml: ""  # random bytes with NULs, not UTF-8
bounds_bool.json: "bounds[2]"  # a boolean where a number belongs
bounds_huge.yaml: "bounds"  # a world of 1e9 m
bounds_inverted.yaml: "bounds"  # xmin > xmax
bounds_string.yaml: "bounds"  # bounds as one string
bounds_three_numbers.yaml: "bounds[3]"  # bounds with only three numbers
comment_only.yaml: ""  # only a comment: the document is null
cruise_above_max.json: "limits"  # cruise_speed above the default max_speed
cruise_equals_max.yaml: "limits"  # cruise_speed equal to max_speed
deep_nesting.json: ""  # arrays nested 20000 deep
drone_as_list.yaml: "drones[1]"  # a drone given as a list
drone_duplicate_id.yaml: "drones[2].id"  # two drones with the same id
drone_id_null.json: "drones[0].id"  # a null id
drone_id_number.yaml: "drones[1].id"  # a numeric id
drone_id_too_long.yaml: "drones[2].id"  # an id of 65 characters
drone_missing_id.yaml: "drones[2].id"  # a drone without id
drone_missing_start.yaml: "drones[1].start"  # a drone without start
drone_radius_list.yaml: "drones[1].radius"  # a radius given as a list
drone_radius_negative.json: "drones[2].radius"  # a negative drone radius
drone_radius_word.yaml: "drones[1].radius"  # a radius given as a word
drone_radius_yes.yaml: "drones[1].radius"  # a YAML boolean (yes) as a radius
drone_radius_zero.yaml: "drones[1].radius"  # a drone radius of 0
drone_unknown_field.yaml: "drones[0].velocity"  # a drone with an unknown field
drones_as_mapping.yaml: "drones"  # drones given as a mapping id -> fields
empty.json: ""  # an empty JSON file
empty.yaml: ""  # an empty file
empty_drones.yaml: "drones"  # an empty drone list
empty_goals.json: "goals"  # an empty goal list
goal_duplicate_id.yaml: "goals[1].id"  # two goals with the same id
goal_id_empty.yaml: "goals[0].id"  # an empty goal id
goal_inside_zone.yaml: "goals[0].position"  # a goal inside a zone
goal_missing_position.yaml: "goals[1].position"  # a goal without position
goal_outside_bounds.yaml: "goals[1].position"  # a goal beyond ymin
goal_position_neg_inf.yaml: "goals[0].position[0]"  # YAML -.inf in a goal position
goal_position_strings.json: "goals[0].position[0]"  # a goal position of words
goal_unknown_field.yaml: "goals[0].approach"  # a goal with an unknown field
goals_as_string.json: "goals"  # goals given as a string
identical_starts.yaml: "drones[2].start"  # two drones at the same start
json_infinity.json: ""  # Infinity, which JSON does not allow
json_nan.json: ""  # NaN, which JSON does not allow
json_negative_infinity.json: ""  # -Infinity, which JSON does not allow
latin1.yaml: ""  # Latin-1 encoded text, not UTF-8
limits_as_list.yaml: "limits"  # limits as a list of numbers
limits_unknown_field.yaml: "limits.max_jerk"  # a limit the contract does not have
malformed_json_single_quotes.json: ""  # single-quoted keys (JavaScript, not JSON)
malformed_json_trailing_comma.json: ""  # a trailing comma in an object
malformed_json_truncated.json: ""  # a file cut off in the middle
malformed_yaml_indent.yaml: ""  # a mapping value where none is allowed (bad indent)
malformed_yaml_unclosed.yaml: ""  # a flow list that is never closed
max_acceleration_zero.yaml: "limits.max_acceleration"  # max_acceleration of 0
max_speed_negative.yaml: "limits.max_speed"  # a negative max_speed
missing_bounds.yaml: "bounds"  # no bounds key
missing_drones.yaml: "drones"  # no drones key
missing_goals.yaml: "goals"  # no goals key
name_empty.yaml: "name"  # an empty name
name_number.json: "name"  # a name that is a number
origin_lat_200.yaml: "origin.lat"  # a latitude of 200 degrees
origin_lon_inf.yaml: "origin.lon"  # YAML .inf longitude
origin_missing_lon.yaml: "origin.lon"  # an origin without lon
overlapping_starts.yaml: "drones[1].start"  # two starts 4 m apart (radii 3 + 3)
schema_pointer_not_a_string.json: "$schema"  # "$schema": 7, not the path of a schema
start_inside_zone.yaml: "drones[1].start"  # a start inside a zone
start_mapping.yaml: "drones[0].start"  # a start as {x, y}
start_nan.yaml: "drones[0].start[0]"  # YAML .nan in a start
start_one_number.yaml: "drones[2].start[1]"  # a start with only x
start_outside_bounds.yaml: "drones[0].start"  # a start beyond xmin
start_string.yaml: "drones[0].start"  # a start as a string
start_three_numbers.yaml: "drones[1].start"  # a start with x, y and z
start_touching_zone.yaml: "drones[2].start"  # a start outside the zone but within its radius inflated by the drone radius
too_many_drones.json: "drones"  # 10,000 drones, more than the 2000 supported
top_level_array.json: ""  # a JSON array at the top level
top_level_list.yaml: ""  # a list at the top level
top_level_number.json: ""  # a JSON number at the top level
top_level_scalar.yaml: ""  # a bare scalar at the top level
unknown_format.yaml: "format"  # a format other than swarmsync.scenario/1
unknown_top_level_field.yaml: "obstacles"  # a misspelt key (obstacles for zones)
whitespace_only.yaml: ""  # only spaces, tabs and newlines
yaml_python_tag.yaml: ""  # a python object tag that safe_load refuses
yaml_tabs.yaml: ""  # tab characters used for indentation
yaml_unhashable_key.yaml: ""  # a list used as a mapping key
zone_as_number.yaml: "zones[1]"  # a zone given as a number
zone_center_inf.yaml: "zones[0].center[1]"  # YAML .inf in a zone centre
zone_missing_radius.yaml: "zones[0].radius"  # a zone without radius
zone_radius_negative.json: "zones[0].radius"  # a negative zone radius
zone_radius_zero.yaml: "zones[1].radius"  # a zone radius of 0
zones_null.yaml: "zones"  # zones: with no value (null)
