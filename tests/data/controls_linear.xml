<?xml version="1.0" encoding="UTF-8"?>
<!-- Hand-made test fixture: a ControlSet whose <defaults> ControlLinear sets use_steps
     (false) for the controls that omit it, a one-node control and a ControlConstant. -->
<OpenSimDocument Version="20302">
	<ControlSet name="fixture">
		<defaults>
			<ControlLinear name="default">
				<use_steps> false </use_steps>
				<x_nodes/>
			</ControlLinear>
		</defaults>
		<objects>
			<ControlLinear name="TRIlong.excitation">
				<x_nodes>
					<ControlLinearNode name="">
						<t>       0.00000000 </t>
						<value>       0.10000000 </value>
					</ControlLinearNode>
					<ControlLinearNode name="">
						<t>       0.10000000 </t>
						<value>       0.50000000 </value>
					</ControlLinearNode>
					<ControlLinearNode name="">
						<t>       0.20000000 </t>
						<value>       0.30000000 </value>
					</ControlLinearNode>
				</x_nodes>
			</ControlLinear>
			<ControlLinear name="TRIlat.excitation">
				<use_steps> true </use_steps>
				<x_nodes>
					<ControlLinearNode><t>0</t><value>0.2</value></ControlLinearNode>
					<ControlLinearNode><t>0.1</t><value>0.4</value></ControlLinearNode>
					<ControlLinearNode><t>0.2</t><value>0.6</value></ControlLinearNode>
				</x_nodes>
			</ControlLinear>
			<ControlLinear name="BRA">
				<x_nodes>
					<ControlLinearNode><t>0.05</t><value>0.25</value></ControlLinearNode>
				</x_nodes>
			</ControlLinear>
			<ControlConstant name="r_shoulder_reserve.excitation">
				<value> -0.5 </value>
			</ControlConstant>
		</objects>
		<groups/>
	</ControlSet>
</OpenSimDocument>
