<!--
  roughconductor_aniso: anisotropic rough gold (GGX, alpha_u 0.08 along dp/du, alpha_v 0.4) on a
  UV-mapped mesh floor whose u axis is turned 30 degrees from its edges, and a Beckmann one
  (alpha_u 0.5, alpha_v 0.2) on the sphere (u along its longitude), a diffuse box, under an area light.
  A small open box (floor, back and side walls, ceiling) for the Mitsuba comparison in
  tests/test_mitsuba_families.py; both renderers load this file as it is.
  Parameters: resx, resy, max_depth (Mitsuba's meaning: 2 = direct light only), spp.
-->
<scene version="3.0.0">
    <default name="resx" value="32"/>
    <default name="resy" value="32"/>
    <default name="max_depth" value="3"/>
    <default name="spp" value="64"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="50"/>
        <transform name="to_world">
            <lookat origin="0, 2.6, 3.2" target="0, 0.3, -0.3" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <bsdf type="roughconductor" id="brushed">
        <string name="distribution" value="ggx"/>
        <float name="alpha_u" value="0.08"/>
        <float name="alpha_v" value="0.4"/>
        <string name="material" value="Au"/>
    </bsdf>
    <bsdf type="roughconductor" id="satin">
        <string name="distribution" value="beckmann"/>
        <float name="alpha_u" value="0.5"/>
        <float name="alpha_v" value="0.2"/>
        <string name="material" value="Cu"/>
    </bsdf>
    <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.6, 0.15, 0.1"/></bsdf>
    <bsdf type="diffuse" id="green"><rgb name="reflectance" value="0.15, 0.5, 0.15"/></bsdf>
    <shape type="obj">
        <string name="filename" value="meshes/floor_uv.obj"/>
        <ref id="brushed"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="1.5"/><translate y="1.5" z="-1.5"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate y="1" angle="90"/><scale value="1.5"/><translate x="-1.5" y="1.5"/></transform>
        <ref id="red"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate y="1" angle="-90"/><scale value="1.5"/><translate x="1.5" y="1.5"/></transform>
        <ref id="green"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="90"/><scale value="1.5"/><translate y="3"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="90"/><scale value="0.4"/><translate x="0.3" y="2.99" z="0.2"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0"/></bsdf>
        <emitter type="area"><rgb name="radiance" value="12, 11, 9"/></emitter>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="0.35" y="0.5" z="0.35"/><rotate y="1" angle="25"/><translate x="-0.6" y="0.5" z="-0.3"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="0.45" y="0.5" z="0.2"/>
        <float name="radius" value="0.5"/>
        <ref id="satin"/>
    </shape>
</scene>
