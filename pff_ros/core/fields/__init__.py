"""Force fields on the plane and their lifted forces on parts (:mod:`.fields`), discrete
actuator grids (:mod:`.grid`), fields laid out in space (:mod:`.layouts`), a plate's
nodal lines (:mod:`.nodal`) and fields from JSON (:mod:`.field_json`)."""
