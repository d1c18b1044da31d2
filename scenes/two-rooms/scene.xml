<!--
  two-rooms: an occluded interior, lit almost only indirectly.

  What it is for: the case importance caching is made for.  A ceiling light hangs in the
  back room, behind a full-height partition with a doorway; the camera
  stands in the front room, which sees the light only through bounces, and a box on its
  floor casts soft indirect shadows.  Most VPLs are invisible from most pixels, so drawing
  VPLs by power alone (method uniform) wastes most shadow rays.

  Data: made for aic_cl from analytic shapes (no external data).
  Parameters: resx, resy, max_depth (2 = direct light only), vpls, cache_points.
-->
<scene version="3.0.0">
    <default name="resx" value="320"/>
    <default name="resy" value="240"/>
    <default name="max_depth" value="5"/>
    <default name="vpls" value="2048"/>
    <default name="cache_points" value="600"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="75"/>
        <transform name="to_world">
            <lookat origin="0.3, 1.3, 2.85" target="-0.2, 1.0, -3" up="0, 1, 0"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
        </film>
    </sensor>
    <bsdf type="twosided" id="wall">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.75, 0.74, 0.72"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="partition">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.55, 0.6, 0.7"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="box">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.25, 0.2"/></bsdf>
    </bsdf>
    <bsdf type="diffuse" id="black">
        <rgb name="reflectance" value="0"/>
    </bsdf>
    <!-- the room: x and z in [-3, 3], y in [0, 3] -->
    <shape type="cube" id="room">
        <transform name="to_world">
            <scale x="3" y="1.5" z="3"/>
            <translate y="1.5"/>
        </transform>
        <ref id="wall"/>
    </shape>
    <!-- the partition at z = -1, floor to ceiling: a doorway for x > 1.5 -->
    <shape type="cube" id="partition">
        <transform name="to_world">
            <scale x="2.25" y="1.5" z="0.05"/>
            <translate x="-0.75" y="1.5" z="-1"/>
        </transform>
        <ref id="partition"/>
    </shape>
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale x="0.45" y="0.4" z="0.45"/>
            <rotate y="1" angle="25"/>
            <translate x="-1.2" y="0.4" z="0.6"/>
        </transform>
        <ref id="box"/>
    </shape>
    <!-- the light: 1 x 0.6 on the back room's ceiling, facing down -->
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale x="0.5" y="0.3"/>
            <rotate x="1" angle="90"/>
            <translate x="-0.5" y="2.98" z="-2"/>
        </transform>
        <ref id="black"/>
        <emitter type="area">
            <rgb name="radiance" value="120, 108, 90"/>
        </emitter>
    </shape>
</scene>
