<!--
  conference: the paper's Conference scene (Yoshida et al., Fig. 6; Table 1: 331,179
  triangles, 5,133 VPLs, 2,478 cache points, 1024 x 768).

  What it is for: a meeting room lit by ceiling fixtures.  The camera looks from a corner
  over the long table and its twelve chairs, with more chairs along the walls.  The
  fixtures hang on both sides of the table, so the table top shadows the chairs' seats and
  the floor under it, and the ceiling and walls are lit by bounced light only.

  Data: "Greg Ward's conference room model, recreated by Kenzie Lamar from various
  sources" (Anat Grynberg and Greg Ward; see copyright.txt, which also says "Scale by
  0.003 to get meters"; no licence terms came with it), geometry only: 331,179 triangles
  from github.com/taqu/BoundingVolumeHierarchy @ 62fa08675d851949e653e102995ec8cd8e2b5384
  (conference.zip, conference.bin).  The source has no materials, normals, UVs, lights
  or camera.

  Changed: materials assigned by rules (scenes/tools/make_paper_scenes.py,
  conference_materials, which also rebuilds meshes/*.obj.gz): triangles are grouped
  into connected components; the table top is the two large components at y 160-185;
  the table base the components under it; chairs the other components under 200 units
  high and across (chairs round the table and along the walls, and a few small stands);
  floor, ceiling and walls the horizontal-low, horizontal-high and other triangles of the
  room's shell (the component with the largest bounding box; horizontal triangles above
  y = 640 of other parts are ceiling too); fittings everything else (doors, boards,
  blinds, frames, rails, and 338 tiny components, each under 5 units across, that hold
  two thirds of the triangles).  Colours chosen by hand, all two-sided diffuse (the
  source's winding is not consistent):
  floor (carpet) 0.16 0.17 0.20, walls 0.70 0.66 0.58, ceiling 0.80 0.80 0.78, table
  (wood) 0.40 0.20 0.09, table base 0.08, chairs (upholstery) 0.45 0.09 0.06,
  fittings 0.55 0.55 0.52.
  Lights (the source has none): 8 ceiling fixtures, emissive rectangles of half sizes
  $fixture_half_x (along x) and $fixture_half_z (along z), by default 180 x 90 units
  (0.54 x 0.27 m), at y = $fixture_y (645), just below the ceiling (y = 650.3), facing
  down, in two rows (z = -500 and 150; the table spans z = -286 to 9) of four
  (x = -450, 150, 750, 1350); radiance $fixture_radiance (60).
  Camera (the source has none): eye (1550, 450, 500), target (400, 80, -250), horizontal
  fov 70.

  Triangles: 331,179 (the paper's) + 16 (fixtures) = 331,195.  The source's 53,627
  zero-area triangles are kept (the loader reports them as its only warning).

  Parameters: resx, resy (film); max_depth (Mitsuba's meaning: 2 = direct light only,
  -1 = unbounded; -1 here because the paper distributes VPLs as Dachsbacher et al. 2014
  do, by light paths that Russian roulette ends, and the room is lit by several bounces);
  vpls, cache_points (the paper's counts); fixture_radiance, fixture_y, fixture_half_x,
  fixture_half_z.
-->
<scene version="3.0.0">
    <default name="resx" value="1024"/>
    <default name="resy" value="768"/>
    <default name="max_depth" value="-1"/>
    <default name="vpls" value="5133"/>
    <default name="cache_points" value="2478"/>
    <default name="fixture_radiance" value="60"/>
    <default name="fixture_y" value="645"/>
    <default name="fixture_half_x" value="90"/>
    <default name="fixture_half_z" value="45"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="70"/>
        <float name="near_clip" value="1"/>
        <float name="far_clip" value="10000"/>
        <transform name="to_world">
            <lookat origin="1550, 450, 500" target="400, 80, -250" up="0, 1, 0"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="fixture">
        <rgb name="reflectance" value="0.8"/>
    </bsdf>
    <bsdf type="twosided" id="floor">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.16, 0.17, 0.20"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="walls">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.70, 0.66, 0.58"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="ceiling">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.80, 0.80, 0.78"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="table">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.40, 0.20, 0.09"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="table_base">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.08, 0.08, 0.08"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="chairs">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.45, 0.09, 0.06"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="fittings">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.55, 0.55, 0.52"/></bsdf>
    </bsdf>
    <shape type="obj" id="floor_mesh">
        <string name="filename" value="meshes/floor.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="floor"/>
    </shape>
    <shape type="obj" id="walls_mesh">
        <string name="filename" value="meshes/walls.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="walls"/>
    </shape>
    <shape type="obj" id="ceiling_mesh">
        <string name="filename" value="meshes/ceiling.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="ceiling"/>
    </shape>
    <shape type="obj" id="table_mesh">
        <string name="filename" value="meshes/table.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="table"/>
    </shape>
    <shape type="obj" id="table_base_mesh">
        <string name="filename" value="meshes/table_base.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="table_base"/>
    </shape>
    <shape type="obj" id="chairs_mesh">
        <string name="filename" value="meshes/chairs.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="chairs"/>
    </shape>
    <shape type="obj" id="fittings_mesh">
        <string name="filename" value="meshes/fittings.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="fittings"/>
    </shape>
    <shape type="rectangle" id="fixture1">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="-450" y="$fixture_y" z="-500"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
    <shape type="rectangle" id="fixture2">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="150" y="$fixture_y" z="-500"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
    <shape type="rectangle" id="fixture3">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="750" y="$fixture_y" z="-500"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
    <shape type="rectangle" id="fixture4">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="1350" y="$fixture_y" z="-500"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
    <shape type="rectangle" id="fixture5">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="-450" y="$fixture_y" z="150"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
    <shape type="rectangle" id="fixture6">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="150" y="$fixture_y" z="150"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
    <shape type="rectangle" id="fixture7">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="750" y="$fixture_y" z="150"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
    <shape type="rectangle" id="fixture8">
        <transform name="to_world">
            <scale x="$fixture_half_x" y="$fixture_half_z"/>
            <rotate x="1" angle="90"/>
            <translate x="1350" y="$fixture_y" z="150"/>
        </transform>
        <ref id="fixture"/>
        <emitter type="area"><rgb name="radiance" value="$fixture_radiance"/></emitter>
    </shape>
</scene>
